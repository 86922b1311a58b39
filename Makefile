# The two commands of the README:
#   make mission   set up if needed, then run a simulated sampling mission
#                  (scoop_mission's flags in ARGS: make mission ARGS="--foxglove --seed 5")
#   make test      set up if needed, then lint and run every test
.PHONY: setup test lint format mission bench clean

setup:
	@tools/bootstrap.sh

test: setup
	@tools/test.sh

lint: setup
	@bash -c 'source tools/env.sh && ruff check . && ruff format --check .'

format: setup
	@bash -c 'source tools/env.sh && ruff format . && ruff check --fix .'

mission: setup
	@tools/mission.sh $(ARGS)

clean:
	rm -rf build install log .bootstrap-stamp
