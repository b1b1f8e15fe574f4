"""LING fleet's client SDK: typed clients of the four services' APIs.

``TranslatorClient``, ``LearnerClient`` and ``KnowledgeClient`` speak gRPC through one channel
factory (``ling_client.channel``: deadlines, retries on UNAVAILABLE, keepalive, credentials:
``trainer_channel()`` for a trainer's script);
their methods take and return the generated ``ling.<service>.v1`` messages and raise
``grpc.RpcError`` as gRPC does; ``field_violations`` reads which request fields an
INVALID_ARGUMENT names. ``RobotClient`` speaks to one robot adapter over Zenoh.
"""

from ling.status import field_violations
from ling_client.channel import ChannelSettings, Keepalive, Retry, open_channel, trainer_channel
from ling_client.knowledge import KnowledgeClient
from ling_client.learner import LearnerClient
from ling_client.robot import ResultFeed, RobotClient, RobotRefused, RobotUnreachable
from ling_client.translator import TranslatorClient

__all__ = [
    "ChannelSettings",
    "Keepalive",
    "KnowledgeClient",
    "LearnerClient",
    "ResultFeed",
    "Retry",
    "RobotClient",
    "RobotRefused",
    "RobotUnreachable",
    "TranslatorClient",
    "field_violations",
    "open_channel",
    "trainer_channel",
]
