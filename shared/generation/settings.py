"""Where the generation service's parts meet: broker, results, run store, store root (``DEPTHGRASP_*``).

One settings model read by the API, the workers and the CLI alike, so they agree without talking:

* no ``DEPTHGRASP_BROKER_URL``: the embedded default, on one machine with no Redis: kombu's filesystem
  transport under ``HOME/broker``, Celery results in files next to it, runs in ``HOME/runs.sqlite``;
* ``DEPTHGRASP_BROKER_URL=redis://...``: the same tasks across machines; runs live in the same Redis
  (``DEPTHGRASP_RUNS_URL`` to choose another), stores under ``DEPTHGRASP_STORE_ROOT`` (a shared folder or
  ``s3://bucket/prefix``; default ``HOME/stores``), the plan cache under ``STORE_ROOT/plan-cache``.
"""

from __future__ import annotations

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class GenerationSettings(BaseSettings):
    """Every field can be set as ``DEPTHGRASP_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="DEPTHGRASP_", frozen=True, extra="ignore")

    broker_url: str | None = Field(None, description="Celery broker; None = embedded filesystem transport")
    result_backend: str | None = Field(None, description="Celery results; None = broker's Redis or files")
    runs_url: str | None = Field(None, description="run store: redis://... or sqlite:///PATH")
    store_root: str | None = Field(None, description="where new run stores go (folder or s3://)")
    stale_after_s: float = Field(600.0, gt=0, description="resend a task sent and never started after the "
                                 "whole run was idle this long (a lost queue)")
    lease_s: float = Field(30.0, gt=0, description="resend a started task whose worker stopped renewing its "
                           "lease for this long (renewed every lease_s / 4)")
    max_deliveries: int = Field(3, ge=1, description="starts of one task before its run fails")
    task_time_limit_s: int = Field(3600, gt=0, description="hard limit of a plan or render task")
    longest_task_s: int = Field(4 * 3600, gt=0, description="longest task of any queue (training)")
    visibility_timeout_s: int | None = Field(None, gt=0, description="Redis redelivery timeout")
    reconcile_interval_s: float = Field(10.0, gt=0, description="how often the coordinator loop looks")
    task_retries: int = Field(3, ge=0, description="retries of a task on a transient store error")

    @property
    def embedded(self) -> bool:
        return self.broker_url is None or self.broker_url.startswith("filesystem://")

    def broker(self) -> str:
        return self.broker_url or "filesystem://"

    def _broker_dir(self, name: str) -> str:
        from shared.home import subdir

        return str(subdir("broker", name))

    def transport_options(self) -> dict:
        """kombu transport options: the filesystem folders, or Redis' visibility timeout."""
        if self.embedded:
            queue = self._broker_dir("queue")
            return {"data_folder_in": queue, "data_folder_out": queue,
                    "control_folder": self._broker_dir("control"), "store_processed": False}
        return {"visibility_timeout": self.visibility_timeout()}

    def visibility_timeout(self) -> int:
        """Seconds before Redis hands an unacknowledged task to another worker: the longest task + 25 %."""
        return self.visibility_timeout_s or int(self.longest_task_s * 1.25)

    def backend(self) -> str:
        if self.result_backend:
            return self.result_backend
        if self.embedded:
            return "file://" + self._broker_dir("results")
        return self.broker()

    def runs(self) -> str:
        if self.runs_url:
            return self.runs_url
        if self.embedded:
            from shared.home import home

            return f"sqlite:///{home() / 'runs.sqlite'}"
        return self.broker()

    def stores(self) -> str:
        if self.store_root:
            return self.store_root
        from shared.home import subdir

        return str(subdir("stores"))
