"""The ship env's render: the episode so far as a picture (matplotlib; Agg unless shown in a window)."""

from __future__ import annotations

import numpy as np


def pyplot(interactive: bool = False):
    """matplotlib's pyplot, on the Agg backend unless ``interactive`` (a window is wanted)."""
    import matplotlib

    if not interactive:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str, dpi: int = 110) -> str:
    """Save ``fig`` as a PNG at ``path`` atomically (never a half-written file) and close it."""
    from ship_gym.io import atomic_write

    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi))
    finally:
        pyplot().close(fig)
    return path


def render_episode(env, mode: str):
    """Draw the episode so far: true position, measurements and the estimator's actions.

    ``mode="rgb_array"`` returns an ``(H, W, 3)`` uint8 picture; ``"human"`` shows it in a window
    (updated in place every step).
    """
    plt = pyplot(interactive=mode == "human")
    hist = env._history
    dt = env.base_model.dt
    h = env.horizon_steps
    fig = getattr(env, "_render_fig", None)
    if fig is None:
        fig, ax = plt.subplots(figsize=(8, 3.6), dpi=80)
        env._render_fig = fig
    ax = fig.axes[0]
    ax.clear()
    t = np.arange(len(hist["q"])) * dt
    ax.plot(t, hist["q"], color="black", lw=1.6, label="true position q")
    ax.plot(t, hist["z"], ".", color="tab:gray", ms=3, label="measurement z")
    if hist["action"]:
        a = np.array([v[0] for v in hist["action"]])
        ta = (np.arange(len(a)) + h) * dt
        label = "estimate q(k|k)" if h == 0 else f"prediction q(k+{h}|k) at its target time"
        ax.plot(ta, a, color="tab:red", lw=1.2, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("heave position (m)")
    ax.set_title(f"{env.spec.id if env.spec else type(env).__name__}: {env.sea_kind} sea")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.canvas.draw()
    if mode == "human":
        plt.pause(0.001)
        return None
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def close_render(env) -> None:
    fig = getattr(env, "_render_fig", None)
    if fig is not None:
        pyplot().close(fig)
        env._render_fig = None
