"""The knowledge service: the shared Learned Knowledge store of (command, formula) pairs (seed sec.
5.4.3), scoped per trainer or shared with the fleet by the trainer's consent.

``entries`` (model, ids, validation), ``store`` (the backend interface and its rules) with
``sqlite_store`` and ``redis_store``, ``index`` (similarity and ranking) checked against
``reference``, ``replica`` (store + index + change feed), ``messages`` and ``servicer`` (gRPC),
``bus`` (Zenoh); see docs/knowledge.md.
"""
