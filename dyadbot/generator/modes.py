"""What the engine waits for before a decision is final: the exact mode or the causal one.

The `Engine` runs the same conditioning, chain sampler, KV cache and role swaps in both
modes; its mode, chosen at construction (`Engine(model, settings, mode=CAUSAL)`), decides
only where a decision may use the future:

- **exact** (offline, `Streamer`): every frame waits for all it can read, so the motion
  does not depend on how the input was chunked and streaming equals offline byte for byte;
- **causal** (live, `dyadbot.live.LiveGenerator`): every decision is taken with what has
  been heard, because a live robot cannot wait. Each step is decoded as soon as its codes
  are drawn, one step per graph call with the codes up to it, so a file played live gives
  the same motion whatever the block size.

Each rule below says what each mode does, and why (docs/live.md, "Causal decoding").
"""

from __future__ import annotations

from dataclasses import dataclass

from dyadbot.generator.model import GeneratorModel


@dataclass(frozen=True)
class Mode:
    name: str
    causal: bool
    # Gaussian smoothing of body and hands when the settings leave it None, in frames:
    # exact 2.5 (docs/evaluation.md "Smoothing"); causal 0, live keeps its latency
    smooth_sigma: float
    # the same for a person's listening frames: exact 4 (docs/evaluation.md "A calmer
    # listener"); causal 0
    listener_smooth_sigma: float

    def chunk_steps(self, asked: int) -> int:
        """Most steps per graph call. Causal: one, so each step's conditioning, speaker and
        decoding are made with the input up to that step, whatever was waiting."""
        return 1 if self.causal else asked

    def roles(self, decided: list[int], speaker: int, missing: int) -> list[int]:
        """The speakers of the next steps. Exact: the turn logic's decisions, a turn dated
        back to its first step once it is confirmed. Causal: the speaker the turn logic has
        settled on so far, for the `missing` steps the conditioning has reached, so a turn
        takes effect at the step where it is confirmed (a cough still never swaps roles)."""
        return [speaker] * max(0, missing) if self.causal else decided

    def codes_ahead(self, model: GeneratorModel, stream: str) -> int:
        """Later codes a decoded frame reads and waits for. Exact: the VQ decoder's whole
        reach. Causal: none, the codes up to the frame's step (the decoders are not causal,
        so the frames differ from the exact ones)."""
        return 0 if self.causal else model.decoder_reach[stream]

    def features_ahead(self, model: GeneratorModel) -> int:
        """Later feature frames a regressed (speaker) face frame reads and waits for. Exact:
        the face regressor's whole reach. Causal: the audio encoder's look-ahead, which the
        step already waited for."""
        return model.chain.lookahead_frames if self.causal else model.face_reach

    @property
    def rejoins(self) -> bool:
        """Causal: the frame before a new step, decoded again with the step's code, differs a
        little from the one already sent; that gap is carried into the step's frames and
        faded out over them (as at a role swap). Exact frames never change: no join."""
        return self.causal

    @property
    def waits_for_flags(self) -> bool:
        """Whether a frame waits for its speaking flags. Causal does not: flags the voice
        activity detector has not decided yet are the latest decided ones."""
        return not self.causal


EXACT = Mode("exact", causal=False, smooth_sigma=2.5, listener_smooth_sigma=4.0)
CAUSAL = Mode("causal", causal=True, smooth_sigma=0.0, listener_smooth_sigma=0.0)
