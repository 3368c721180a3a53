"""The generator runtime: conversation audio → both people's SMPL-X motion, on a CPU.

onnxruntime and numpy only — importing this package never imports torch.

    from dyadbot.generator import load_model, load_conversation, generate
    model = load_model("dyadbot/models/default")
    motion = generate(model, load_conversation("talk.wav"))      # DyadMotion, 2 people
    motion.save("talk_motion.npz")

Streaming: `Streamer(model).push(chunk)` → list of `MotionWindow`. Live generation is the
same engine in the causal mode (`mode=CAUSAL`, `dyadbot.generator.modes`). See
docs/generator.md.
"""

from dyadbot.generator.conversation import Conversation, load_conversation
from dyadbot.generator.engine import Engine, GenerationSettings, MotionWindow
from dyadbot.generator.errors import ConversationError, ModelDirError
from dyadbot.generator.model import GeneratorModel, load_model
from dyadbot.generator.modes import CAUSAL, EXACT, Mode
from dyadbot.generator.offline import generate, style_vector
from dyadbot.generator.sampling import SamplingSettings
from dyadbot.generator.streaming import Streamer
from dyadbot.generator.turns import Turns, read_turns
from dyadbot.generator.vad import VadSettings, VoiceActivity

__all__ = [
    "CAUSAL", "EXACT", "Conversation", "ConversationError", "Engine", "GenerationSettings",
    "GeneratorModel", "Mode", "ModelDirError", "MotionWindow", "SamplingSettings", "Streamer",
    "Turns", "VadSettings", "VoiceActivity", "generate", "load_conversation", "load_model",
    "read_turns", "style_vector",
]
