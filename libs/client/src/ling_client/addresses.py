"""Where each gRPC service listens unless told otherwise: a fleet on one machine, on loopback.

The services take their default ``LING_GRPC_ADDRESS`` from here, and clients, the launcher
and the examples their default peers, so that a port is written once.
"""

from __future__ import annotations

PORTS = {"translator": 50051, "knowledge": 50052, "learner": 50053}
TRANSLATOR = f"127.0.0.1:{PORTS['translator']}"
KNOWLEDGE = f"127.0.0.1:{PORTS['knowledge']}"
LEARNER = f"127.0.0.1:{PORTS['learner']}"
