"""Store, find, share, confirm and delete Learned Knowledge with the knowledge store's gRPC API.

python examples/knowledge.py --knowledge 127.0.0.1:50052 --trainer ann
"""

from __future__ import annotations

import argparse

from ling.knowledge.v1 import knowledge_pb2
from ling_client import KnowledgeClient, addresses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knowledge", default=addresses.KNOWLEDGE, help="host:port")
    parser.add_argument("--trainer", default="ann")
    parser.add_argument("--fleet", default="home")
    args = parser.parse_args()

    with KnowledgeClient(args.knowledge) as knowledge:
        # A teaching: a command and the formula it meant, private to its trainer until shared.
        put = knowledge.put(
            knowledge_pb2.KnowledgeEntry(
                command="patrol between the window and the fridge",
                formula="G F (window & F fridge)",
                environment="living_room",
                trainer=args.trainer,
                robot="kuri-1",
                fleet=args.fleet,
                scope=knowledge_pb2.SCOPE_PRIVATE,
            )
        )
        entry = put.entry
        print(f"stored {entry.id} ({'new' if put.created else 'taught again'})")

        # Lookup finds entries by how similar their commands are to a new one.
        found = knowledge.lookup(
            knowledge_pb2.LookupRequest(
                command="go back and forth from the window to the fridge",
                trainer=args.trainer,
                fleet=args.fleet,
                k=3,
            )
        )
        for match in found.matches:
            print(f"{match.score:.2f}  {match.entry.command!r} -> {match.entry.formula}")

        # Sharing makes it the fleet's; entries() pages through what a trainer can see.
        shared = knowledge.share(entry.id, args.trainer)
        print("now", knowledge_pb2.Scope.Name(shared.scope))
        seen = [e.id for e in knowledge.entries(trainer="someone-else", fleet=args.fleet)]
        print(f"another trainer sees it: {entry.id in seen}")
        # Another trainer of the fleet vouches for it: only then do their robots carry it out
        # without feedback (the knowledge service's LING_KNOWLEDGE_CONFIRMATIONS, 1).
        vouched = knowledge.confirm(entry.id, "someone-else", args.fleet)
        print("confirmed by", ", ".join(c.trainer for c in vouched.confirmations))
        knowledge.delete(entry.id, args.trainer)
        print("deleted", entry.id)


if __name__ == "__main__":
    main()
