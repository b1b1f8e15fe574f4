"""Who may do what in the fleet: certificates (``pki``), trainers' tokens (``tokens``), the
caller of a call (``principal``), and the bus's access control (``acl``). docs/security.md."""
