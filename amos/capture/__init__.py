"""MCAP capture of the online stack: typed topic records, recorder, tolerant reader, run reader.

The capture is the project's contract: ``records`` defines each topic's
message and JSON schema (``TOPICS``), ``Recorder`` writes them, and
``read_run`` turns a file (complete, cut off or damaged) into a
``RunRecord`` saying what was lost. ``read_capture`` is the lower level
(raw messages in file order)."""

from amos.lazy import lazy_exports

#: Where each public name lives; the submodule is imported on first use, so `amos run` can start its
#: classifier process before the recorder's and the live view's imports (mcap, zstandard, foxglove).
_HOMES = {
    "CaptureError": "errors", "CaptureWriteError": "errors",
    "CaptureLogHandler": "loghandler",
    "Capture": "reader", "CaptureMessage": "reader", "LostChunk": "reader", "read_capture": "reader",
    "METADATA_NAME": "recorder", "Recorder": "recorder", "RecorderStats": "recorder", "encode_message": "recorder",
    "CAMERA_TOPIC": "records", "COMPRESSED_IMAGE": "records", "LOG_TOPIC": "records", "NEURONS_TOPIC": "records",
    "RECORDS": "records", "SUMMARY_TOPIC": "records", "TOPICS": "records", "BytesRecord": "records",
    "ClassificationRecord": "records", "CommandsRecord": "records", "DecisionRecord": "records",
    "EventRecord": "records", "ImageRecord": "records", "LinkErrorRecord": "records", "LogEntry": "records",
    "LogLevel": "records", "NeuronsRecord": "records", "Record": "records", "SensorsRecord": "records",
    "StopReason": "records", "SummaryRecord": "records", "Time": "records", "TopicSpec": "records",
    "ASSERTIONS_TOPIC": "run", "TRUTH_TOPIC": "run", "ImageFrame": "run", "Losses": "run", "RunRecord": "run",
    "Stamped": "run", "read_run": "run", "run_record": "run",
}


__getattr__ = lazy_exports(__name__, _HOMES)


__all__ = sorted(_HOMES)
