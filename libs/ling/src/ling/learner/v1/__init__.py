"""Generated protobuf code of proto/ling/learner/v1 (``make proto``; not in git)."""
