"""The evaluation seed of a run: public and reproducible, or secret when user code is ranked.

The evaluation episodes are a function of one integer seed (the native vector env reset with it;
on the recorded ids it also picks the evaluation windows). A public seed lets anyone rerun the
tables digit for digit, but it also lets an entrant replay the episodes inside its worker. So:

* without user entrants a run uses the public seed :data:`~ship_gym.task.EVAL_SEED` (or ``--seed``);
* whenever user code is scored, the run draws a secret seed from the operating system
  (:func:`secrets.randbits`, :data:`SECRET_BITS` bits, offset by ``EVAL_SEED`` so that it is an
  evaluation seed and never a training one). It stays in the arena's processes while user code
  runs (never in argv, the environment, a file or a message to a user worker); the run commits
  to it at the start by printing and recording its SHA-256 (:attr:`EvaluationSeed.commitment`, of
  the seed's decimal digits) and reveals it when every run has finished, in the tables and the
  page, so that anyone can rerun the same episodes with ``--seed`` and check every digit;
* ``--seed N`` with user entrants is allowed, but the run is then marked
  "public seed: not tamper-proof".
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass

from ship_gym.task import EVAL_SEED

SECRET_BITS = 128
"""Entropy of a secret seed."""

MAX_SEED = EVAL_SEED + 2**SECRET_BITS - 1
"""The largest seed a run can draw (and so the largest ``--seed`` that reruns one)."""

NOT_TAMPER_PROOF = "public seed: not tamper-proof"
UNSANDBOXED = "unsandboxed"


def commitment(seed: int) -> str:
    """SHA-256 (hex) of the seed's decimal digits: ``sha256(str(seed).encode())``."""
    return hashlib.sha256(str(int(seed)).encode()).hexdigest()


@dataclass(frozen=True)
class EvaluationSeed:
    """A run's evaluation seed; ``secret`` when drawn for this run and not yet revealed."""

    value: int
    secret: bool = False

    @classmethod
    def draw(cls) -> "EvaluationSeed":
        return cls(EVAL_SEED + secrets.randbits(SECRET_BITS), secret=True)

    @classmethod
    def choose(cls, seed: int | None, user_code: bool) -> "EvaluationSeed":
        """``seed`` when given; else a secret one when user code is scored, else the public :data:`EVAL_SEED`."""
        if seed is not None:
            return cls(int(seed))
        return cls.draw() if user_code else cls(EVAL_SEED)

    @property
    def commitment(self) -> str:
        return commitment(self.value)

    def committed_line(self) -> str:
        """What a run with a secret seed says at its start: the commitment, not the seed."""
        return (f"ship-gym: user code is scored on the episodes of a secret seed drawn for this run; its SHA-256 "
                f"is {self.commitment}, and the seed is revealed when every run has finished")

    def revealed_line(self) -> str:
        """What it says when no user code runs any more: the seed, and how to rerun its episodes."""
        return (f"ship-gym: the secret seed was {self.value} (SHA-256 {self.commitment}); "
                f"--seed {self.value} reruns the same episodes")

    def meta(self, user_code: bool, sandboxed: bool, revealed: bool) -> dict:
        """What the tables and the page record of the seed and the seal: the seed (a secret one only
        once ``revealed``), its SHA-256 and, when user code ran, how sealed the run was."""
        meta = {"seed": self.value if (revealed or not self.secret) else None}
        if not user_code:
            return meta
        meta["seed_sha256"] = self.commitment
        notes = ["secret seed, committed to at the start" + (" and revealed at the end" if revealed else "")
                 if self.secret else NOT_TAMPER_PROOF]
        notes.append("user entrants sandboxed (bubblewrap)" if sandboxed else UNSANDBOXED)
        meta["seal"] = "; ".join(notes)
        return meta


def seal_line(meta: dict) -> str:
    """One sentence on the seed and the seal of a run from its recorded ``meta`` ('' when no user code ran)."""
    if not meta.get("seal"):
        return ""
    seed = meta.get("seed")
    shown = "not revealed yet" if seed in (None, "") else str(seed)
    return f"Evaluation seed {shown} (SHA-256 {meta.get('seed_sha256', '')}): {meta['seal']}."


__all__ = ["MAX_SEED", "NOT_TAMPER_PROOF", "SECRET_BITS", "UNSANDBOXED", "EvaluationSeed", "commitment", "seal_line"]
