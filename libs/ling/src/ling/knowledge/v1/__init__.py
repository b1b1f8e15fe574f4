"""Generated protobuf code of proto/ling/knowledge/v1 (``make proto``; not in git)."""
