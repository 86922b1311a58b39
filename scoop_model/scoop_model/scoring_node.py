"""``/scoop_scorer``: serves ``~/score_actions`` (scoop_msgs/srv/ScoreActions).

Parameters (validated on set):
- ``model_path`` (string): the default model (header .json); empty = the package's
  committed default model (share/scoop_model/models/default.json).
- ``extra_models`` (string[]): more models as ``name=path``, selectable by request.model.
- ``max_candidates`` (int, 1..200000): requests with more candidates get TOO_LARGE.
- ``cache_size`` (int, 1..64): observations whose features are kept.
- ``num_threads`` (int, 1..64): torch CPU threads.
- ``max_pending`` (int, 0..64): requests that may wait while one is scored; more get BUSY.

Load: one worker thread scores one request at a time (torch's ``num_threads`` share the cores
within a request; two at once would only split them and double the memory). The service
callback is a coroutine, so the executor keeps taking requests off the wire while the worker
scores: each is queued, or answered BUSY at once when ``max_pending`` are already waiting, and
none is left in the middleware's history to be dropped (its depth, ``REQUEST_QUEUE_DEPTH``, is
above the largest ``max_pending``). A full-grid request is about 24 MB, so the queue bounds the
node's memory to about (1 + max_pending) x 24 MB of requests.

A model that does not load (missing, truncated, random or empty weights, wrong architecture)
is a ``ModelError`` naming the file: at start-up the node prints that one line and exits with
code 2; at run time the parameter change is refused with it and the old models stay.
"""

from __future__ import annotations

import hashlib
import queue
import threading
from pathlib import Path

import torch
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from scoop_model.conversions import fill_error, fill_response, request_from_msg
from scoop_model.errors import ModelError
from scoop_model.model_files import load_one_model
from scoop_model.model_io import LoadedModel, model_paths
from scoop_model.scoring import Scorer, ScoreStatus, ScoringError
from scoop_msgs.srv import ScoreActions
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level


def default_model_path() -> str:
    """The committed default model: the installed share directory, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory("scoop_model")) / "models" / "default.json"
        if p.is_file():
            return str(p)
    except Exception:
        pass
    return str(Path(__file__).resolve().parents[1] / "models" / "default.json")


REQUEST_QUEUE_DEPTH = 100  # middleware history of ~/score_actions: above max_pending's maximum
MAX_PENDING_LIMIT = 64
_MODEL_PARAMETERS = ("model_path", "extra_models")

PARAMETERS = (
    Param("model_path", "str", "", "default model header (.json); empty = the package's default model"),
    Param("extra_models", "str[]", [""], "more models, each 'name=path', selected by request.model"),
    Param("max_candidates", "int", 20000, "most candidate actions per request", range=(1, 200000)),
    Param("cache_size", "int", 8, "observations whose CNN features are cached", range=(1, 64)),
    Param("num_threads", "int", 2, "torch CPU threads", range=(1, 64)),
    Param(
        "max_pending",
        "int",
        16,
        "requests that may wait while one is scored; more are answered BUSY",
        range=(0, MAX_PENDING_LIMIT),
    ),
    *DIAGNOSTIC_PARAMETERS,
)


def model_id(path: str) -> str:
    """The id of a model's files: the first 12 hex digits of the sha256 of its header and weights
    ("" when they cannot be read)."""
    h = hashlib.sha256()
    try:
        for part in model_paths(path):
            h.update(Path(part).read_bytes())
    except OSError:
        return ""
    return h.hexdigest()[:12]


def load_models(model_path: str, extra: list[str]) -> tuple[dict[str, LoadedModel], str]:
    """Load the default model and the ``name=path`` extras; returns (models, default name)."""
    default = load_one_model(model_path or default_model_path())
    models = {default.name: default}
    for item in extra:
        if not item:
            continue
        if "=" not in item:
            raise ModelError(f"extra_models entry {item!r} must be name=path")
        name, path = item.split("=", 1)
        models[name.strip()] = load_one_model(path.strip(), name=name.strip())
    return models, default.name


class _Job:
    """A request waiting for the worker; ``done`` is awaited by the service coroutine."""

    def __init__(self, request: ScoreActions.Request, response: ScoreActions.Response) -> None:
        self.request = request
        self.response = response
        self.done = Future()


class ScoringNode(Node):
    def __init__(self) -> None:
        super().__init__("scoop_scorer")
        self.params = Parameters(self, PARAMETERS, validate=self._check, apply=self._apply)
        self._loaded: tuple[tuple, dict[str, LoadedModel], str] | None = None  # validated, not applied
        torch.set_num_threads(self.get_parameter("num_threads").value)
        models, default = load_models(
            self.get_parameter("model_path").value, list(self.get_parameter("extra_models").value)
        )
        self.scorer = Scorer(
            models,
            default,
            self.get_parameter("max_candidates").value,
            self.get_parameter("cache_size").value,
        )
        self.max_pending = int(self.get_parameter("max_pending").value)
        self.diagnostics = Diagnostics(self)
        self._describe_models()
        self.diagnostics.health.add_values(lambda: [("requests queued or scoring", self._jobs_in)])
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self._jobs_in = 0  # jobs queued or being scored
        self._lock = threading.Lock()
        self._wake = self.create_guard_condition(lambda: None)  # the executor polls finished jobs
        self._worker = threading.Thread(target=self._work, name="scorer", daemon=True)
        self._worker.start()
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=REQUEST_QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE
        )
        self.create_service(
            ScoreActions,
            "~/score_actions",
            self.diagnostics.timed("~/score_actions", self._score),
            qos_profile=qos,
            callback_group=ReentrantCallbackGroup(),
        )
        self.get_logger().info(
            f"serving {self.resolve_service_name('~/score_actions')} with models {', '.join(models)} (default {default})"
        )

    def _describe_models(self) -> None:
        """/diagnostics: the models served, the default and the id of its files."""
        health = self.diagnostics.health
        default, path = self.scorer.default, self.params["model_path"] or default_model_path()
        ident = model_id(path)
        health.set("models", ", ".join(self.scorer.models))
        health.set("default model", default)
        health.set("default model path", path)
        health.set("default model id", ident)
        health.set_state(Level.OK, f"serving model {default} (id {ident})")

    def _check(self, changes: dict) -> str:
        """On set: new models must load (the old ones stay until they do)."""
        if not any(name in changes for name in _MODEL_PARAMETERS):
            return ""
        values = self.params.values(changes)
        key = (values["model_path"], tuple(values["extra_models"]))
        try:
            models, default = load_models(key[0], list(key[1]))
        except ModelError as exc:
            return str(exc)
        self._loaded = (key, models, default)
        return ""

    def _apply(self, changes: dict) -> None:
        """After set: score with the loaded models and the new limits."""
        if any(name in changes for name in _MODEL_PARAMETERS):
            key = (self.params["model_path"], tuple(self.params["extra_models"]))
            loaded, self._loaded = self._loaded, None
            models, default = loaded[1:] if loaded and loaded[0] == key else load_models(key[0], list(key[1]))
            self.scorer = Scorer(models, default, self.scorer.max_candidates, self.scorer.cache_size)
            self._describe_models()
        if "max_candidates" in changes:
            self.scorer.max_candidates = int(changes["max_candidates"])
        if "cache_size" in changes:
            self.scorer.cache_size = int(changes["cache_size"])
            self.scorer.clear_cache()
        if "num_threads" in changes:
            torch.set_num_threads(int(changes["num_threads"]))
        if "max_pending" in changes:
            self.max_pending = int(changes["max_pending"])

    async def _score(
        self, request: ScoreActions.Request, response: ScoreActions.Response
    ) -> ScoreActions.Response:
        """Queue the request for the worker (or answer BUSY) and wait for its answer."""
        with self._lock:
            waiting = self._jobs_in - 1  # the others wait behind the one being scored
            if waiting >= self.max_pending:
                return fill_error(
                    response,
                    ScoreStatus.BUSY,
                    f"busy: one request is being scored and {waiting} are waiting "
                    f"(max_pending {self.max_pending}); retry later",
                    request.model,
                )
            self._jobs_in += 1
        job = _Job(request, response)
        self._jobs.put(job)
        return await job.done

    def _work(self) -> None:
        """The worker thread: score queued jobs in arrival order until the node is destroyed."""
        while (job := self._jobs.get()) is not None:
            try:
                job.done.set_result(self._score_now(job.request, job.response))
            finally:
                with self._lock:
                    self._jobs_in -= 1
                self._wake.trigger()

    def destroy_node(self) -> None:
        self._jobs.put(None)
        super().destroy_node()

    def _score_now(
        self, request: ScoreActions.Request, response: ScoreActions.Response
    ) -> ScoreActions.Response:
        try:
            result = self.scorer.score(request_from_msg(request))
        except ScoringError as exc:
            self.get_logger().warning(f"score_actions: {exc}")
            return fill_error(response, exc.code, str(exc), request.model)
        except ModelError as exc:
            self.get_logger().error(f"score_actions: {exc}")
            return fill_error(response, ScoreStatus.MODEL_ERROR, str(exc), request.model)
        except Exception as exc:  # the worker must outlive any request: answer it, log the cause
            self.get_logger().error(f"score_actions: unexpected {type(exc).__name__}: {exc}")
            return fill_error(
                response, ScoreStatus.MODEL_ERROR, f"{type(exc).__name__}: {exc}", request.model
            )
        return fill_response(response, result)


def main(args: list[str] | None = None) -> None:
    # a model that does not load is a configuration error: one line, exit code 2
    run(ScoringNode, args=args, executor="single", startup_errors=(ModelError,))


if __name__ == "__main__":
    main()
