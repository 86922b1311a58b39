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

import queue
import sys
import threading
from pathlib import Path

import rclpy
import torch
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from scoop_model.conversions import fill_error, fill_response, request_from_msg
from scoop_model.errors import ModelError
from scoop_model.model_files import load_one_model
from scoop_model.model_io import LoadedModel
from scoop_model.scoring import Scorer, ScoreStatus, ScoringError
from scoop_msgs.srv import ScoreActions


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


def _int_range(lo: int, hi: int) -> list[IntegerRange]:
    return [IntegerRange(from_value=lo, to_value=hi, step=1)]


REQUEST_QUEUE_DEPTH = 100  # middleware history of ~/score_actions: above max_pending's maximum
MAX_PENDING_LIMIT = 64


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
        self.declare_parameter(
            "model_path",
            "",
            ParameterDescriptor(
                description="default model header (.json); empty = the package's default model"
            ),
        )
        self.declare_parameter(
            "extra_models",
            [""],
            ParameterDescriptor(description="more models, each 'name=path', selected by request.model"),
        )
        self.declare_parameter(
            "max_candidates",
            20000,
            ParameterDescriptor(
                description="most candidate actions per request", integer_range=_int_range(1, 200000)
            ),
        )
        self.declare_parameter(
            "cache_size",
            8,
            ParameterDescriptor(
                description="observations whose CNN features are cached", integer_range=_int_range(1, 64)
            ),
        )
        self.declare_parameter(
            "num_threads",
            2,
            ParameterDescriptor(description="torch CPU threads", integer_range=_int_range(1, 64)),
        )
        self.declare_parameter(
            "max_pending",
            16,
            ParameterDescriptor(
                description="requests that may wait while one is scored; more are answered BUSY",
                integer_range=_int_range(0, MAX_PENDING_LIMIT),
            ),
        )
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
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self._jobs_in = 0  # jobs queued or being scored
        self._lock = threading.Lock()
        self._wake = self.create_guard_condition(lambda: None)  # the executor polls finished jobs
        self._worker = threading.Thread(target=self._work, name="scorer", daemon=True)
        self._worker.start()
        self.add_on_set_parameters_callback(self._on_set)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=REQUEST_QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE
        )
        self.create_service(
            ScoreActions,
            "~/score_actions",
            self._score,
            qos_profile=qos,
            callback_group=ReentrantCallbackGroup(),
        )
        self.get_logger().info(
            f"serving {self.resolve_service_name('~/score_actions')} with models {', '.join(models)} (default {default})"
        )

    def _on_set(self, params) -> SetParametersResult:
        values = {p.name: p.value for p in params}
        model_path = values.get("model_path", self.get_parameter("model_path").value)
        extra = values.get("extra_models", self.get_parameter("extra_models").value)
        if "model_path" in values or "extra_models" in values:
            try:
                models, default = load_models(model_path, list(extra))
            except ModelError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.scorer = Scorer(models, default, self.scorer.max_candidates, self.scorer.cache_size)
        if "max_candidates" in values:
            self.scorer.max_candidates = int(values["max_candidates"])
        if "cache_size" in values:
            self.scorer.cache_size = int(values["cache_size"])
            self.scorer.clear_cache()
        if "num_threads" in values:
            torch.set_num_threads(int(values["num_threads"]))
        if "max_pending" in values:
            self.max_pending = int(values["max_pending"])
        return SetParametersResult(successful=True)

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
    rclpy.init(args=args)
    try:
        node = ScoringNode()
    except ModelError as exc:
        print(f"scoring_node: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        sys.exit(2)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
