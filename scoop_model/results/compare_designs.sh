#!/usr/bin/env bash
# CoDeGa kernel designs / calibration / target side by side (scoop_model README, "CoDeGa's kernel
# features"). Trains each variant per seed (1 thread, nice), evaluates each variant on its own
# (scoop_evaluate groups models by method) and prints one summary row per variant.
# Usage (after `source tools/env.sh`):
#   scoop_model/results/compare_designs.sh OFFLINE_DB TEST_DB OUT [SEEDS] [VARIANTS] [PATCH_SPEC_JSON]
# Variants: mean, final, fold-average, final-nocal (calibration fraction 0), and any of them with
# the suffix -sqrt (--volume-transform sqrt, the default since the simulator measurement), -raw
# (--volume-transform none: the volume itself) or -p15 (--patience-mean 15).
set -euo pipefail
off=$1; test=$2; out=$3; seeds=${4:-"0 1 2"}
variants=${5:-"mean final fold-average mean-sqrt final-sqrt fold-average-sqrt"}
spec=${6:-}
common=(--data "$off" --threads 1 --no-progress)
[ -n "$spec" ] && common+=(--patch-spec "$spec")
mkdir -p "$out/models"
for seed in $seeds; do
  for v in $variants; do
    m="$out/models/${v}_s${seed}"
    [ -f "$m.json" ] && continue
    flags=(); base=$v
    case $base in *-p15) flags+=(--patience-mean 15); base=${base%-p15};; esac
    case $base in *-sqrt) flags+=(--volume-transform sqrt); base=${base%-sqrt};; esac
    case $base in *-raw) flags+=(--volume-transform none); base=${base%-raw};; esac
    case $base in *-nocal) flags+=(--calibration-fraction 0); base=${base%-nocal};; esac
    if [ "$base" = mean ]; then flags+=(--method mean); else flags+=(--method codega --kernel-design "$base"); fi
    nice scoop_train "${flags[@]}" "${common[@]}" --seed "$seed" --out "$m"
  done
done
for v in $variants; do
  ms=(); for seed in $seeds; do ms+=("$out/models/${v}_s${seed}.json"); done
  [ -f "$out/eval_$v/results.json" ] || nice scoop_evaluate --data "$test" --models "${ms[@]}" \
    --out "$out/eval_$v" --threads 1 --no-progress > "$out/eval_$v.log"
done
python - "$out" $variants <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
print("| variant | 0-shot | 5-shot | 10-shot | 0* | 5* | 10* | avg att | max att | z2 0 | z2 10 | cover 0* | cover 10* |")
print("|" + " --- |" * 13)
for v in sys.argv[2:]:
    r = json.loads((out / f"eval_{v}" / "results.json").read_text())
    t1, t2, c = r["table1"][0], r["table2"][0], r["calibration"][0]
    cells = [t1[k] for k in ("0-shot", "5-shot", "10-shot", "0-shot*", "5-shot*", "10-shot*")]
    print(f"| {v} | " + " | ".join(f"{x:.1f}" for x in cells)
          + f" | {t2['avg_attempts']:.1f} | {t2['max_attempts']} | {c['z2 0-shot']:.2f} | {c['z2 10-shot']:.2f}"
          + f" | {c['cover 0-shot*']:.0f} % | {c['cover 10-shot*']:.0f} % |")
PY
