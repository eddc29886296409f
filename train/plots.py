"""Learning-curve figures of a training run: the pose networks' and the head net's."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402

from stereohead.pose import ANGLES  # noqa: E402

__all__ = ["plot_learning_curve", "plot_head_net_curve"]


def plot_learning_curve(history: list[dict], out_png: str | Path, title: str = "",
                        loss_label: str = "MSE, normalised angles") -> Path:
    """PNG of the training loss and the validation MAE per angle against the epoch.

    Parameters
    ----------
    history : list of dict
        One row per epoch with ``epoch``, ``train_loss`` and, when there was a
        validation split, ``val_mae`` ({angle: degrees}).
    out_png : path
    title : str
    loss_label : str
        What the training loss is, the left panel's title.

    Returns
    -------
    Path
    """
    epochs = [row["epoch"] for row in history]
    fig, (ax_loss, ax_mae) = plt.subplots(1, 2, figsize=(10, 4))
    ax_loss.semilogy(epochs, [row["train_loss"] for row in history], color="k")
    ax_loss.set(xlabel="epoch", ylabel="training loss (summed over the outputs)")
    ax_loss.set_title(loss_label, fontsize=9)
    validated = [row for row in history if "val_mae" in row]
    for angle in ANGLES:
        ax_mae.plot([row["epoch"] for row in validated], [row["val_mae"][angle] for row in validated], label=angle)
    # The nets as trained: test-time averaging (model.json's inference) is not applied here.
    ax_mae.set(xlabel="epoch", ylabel="validation MAE (deg), plain net")
    if validated:
        ax_mae.legend()
        ax_mae.grid(alpha=0.3)
    else:
        ax_mae.text(0.5, 0.5, "no validation split", ha="center", va="center", transform=ax_mae.transAxes)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return out_png


def plot_head_net_curve(curve: list[dict], out_png) -> Path:
    """PNG of the training loss and the held-out head map's IoU, recall and precision against the epoch."""
    epochs = [row["epoch"] for row in curve]
    fig, (ax_loss, ax_val) = plt.subplots(1, 2, figsize=(10, 4))
    ax_loss.semilogy(epochs, [row["loss"] for row in curve], color="k")
    ax_loss.set(xlabel="epoch", ylabel="training loss (cross-entropy + Dice)")
    validated = bool(curve) and "val_iou" in curve[0]
    for key in ("iou", "recall", "precision") if validated else ():
        ax_val.plot(epochs, [row[f"val_{key}"] for row in curve], label=key)
    ax_val.set(xlabel="epoch", ylabel="held-out head map", ylim=(0, 1))
    if validated:
        ax_val.legend()
        ax_val.grid(alpha=0.3)
    else:
        ax_val.text(0.5, 0.5, "no identities held out", ha="center", va="center", transform=ax_val.transAxes)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return out_png
