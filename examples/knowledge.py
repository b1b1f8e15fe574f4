"""Store, find, share, confirm and delete Learned Knowledge with the knowledge store's gRPC API.

export LING_TOKEN="$(ling token issue ann)"
python examples/knowledge.py --knowledge 127.0.0.1:50052
"""

from __future__ import annotations

import argparse

from ling.knowledge.v1 import knowledge_pb2
from ling_client import KnowledgeClient, addresses, trainer_channel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knowledge", default=addresses.KNOWLEDGE, help="host:port")
    parser.add_argument(
        "--other-token", help="another trainer of the fleet, who sees what is shared"
    )
    args = parser.parse_args()
    channel = trainer_channel()  # this machine's certificate, as the trainer of LING_TOKEN

    with KnowledgeClient(args.knowledge, channel) as knowledge:
        # A teaching: a command and the formula it meant, private to its trainer until shared.
        put = knowledge.put(
            knowledge_pb2.KnowledgeEntry(
                command="patrol between the window and the fridge",
                formula="G F (window & F fridge)",
                environment="living_room",
                robot="kuri-1",  # the trainer and fleet are the token's
                scope=knowledge_pb2.SCOPE_PRIVATE,
            )
        )
        entry = put.entry
        print(f"stored {entry.id} ({'new' if put.created else 'taught again'})")

        # Lookup finds entries by how similar their commands are to a new one.
        found = knowledge.lookup(
            knowledge_pb2.LookupRequest(
                command="go back and forth from the window to the fridge",
                k=3,
            )
        )
        for match in found.matches:
            print(f"{match.score:.2f}  {match.entry.command!r} -> {match.entry.formula}")

        # Sharing makes it the fleet's; entries() pages through what a trainer can see.
        shared = knowledge.share(entry.id)
        print("now", knowledge_pb2.Scope.Name(shared.scope))
        if args.other_token:
            with KnowledgeClient(args.knowledge, trainer_channel(args.other_token)) as theirs:
                seen = [e.id for e in theirs.entries()]
                print(f"another trainer sees it: {entry.id in seen}")
                # They vouch for it: only then do their robots carry it out without feedback
                # (the knowledge service's LING_KNOWLEDGE_CONFIRMATIONS, 1).
                vouched = theirs.confirm(entry.id)
            print("confirmed by", ", ".join(c.trainer for c in vouched.confirmations))
        knowledge.delete(entry.id)
        print("deleted", entry.id)


if __name__ == "__main__":
    main()
