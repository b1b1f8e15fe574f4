"""Who may do what in the fleet: certificates (``pki``), trainers' tokens (``tokens``), the
caller of a call (``principal``), mutual TLS for gRPC (``transport``), and the bus's access
control (``acl``). docs/security.md."""
