"""The online stack's runtime: control loop, clock, vision worker, safety, `amos run`."""

from amos.lazy import lazy_exports

#: Where each public name lives; the submodule is imported on first use, so `amos run` can start
#: its classifier process (amos.runtime.classifier_process) before the loop's imports.
_HOMES = {
    "PERIOD_NS": "clock", "LockstepClock": "clock", "RealtimeClock": "clock", "TimingStats": "clock",
    "EXIT_CAPTURE_FAILED": "config", "EXIT_INTERRUPTED": "config", "EXIT_OK": "config",
    "EXIT_SAFETY_STOP": "config", "EXIT_SIGNAL_BASE": "config", "RunConfig": "config", "RunSummary": "config",
    "RunError": "errors",
    "run_metadata": "loop", "run_stack": "loop",
    "LinkWatchdog": "safety", "standing_posture": "safety",
}


__getattr__ = lazy_exports(__name__, _HOMES)


__all__ = sorted(_HOMES)
