"""Generated protobuf code of proto/ling/translator/v1 (``make proto``; not in git)."""
