"""The knowledge service: the shared Learned Knowledge store of (command, formula) pairs (seed sec.
5.4.3), scoped per trainer or shared with the fleet by the trainer's consent.

``entries`` (model, ids, validation), ``store`` (the backend interface) with ``sqlite_store`` and
``redis_store``, ``index`` (similarity and ranking), ``replica`` (store + index + change feed),
``servicer`` (gRPC), ``bus`` (Zenoh); docs/knowledge.md.
"""
