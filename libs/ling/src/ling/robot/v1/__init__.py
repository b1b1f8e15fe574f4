"""Generated protobuf code of proto/ling/robot/v1 (``make proto``; not in git)."""
