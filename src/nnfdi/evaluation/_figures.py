"""Figures of the reproduction (PNG, matplotlib Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "heatmap_figure",
    "probability_figure",
    "residual_figure",
    "trajectory_figure",
    "validation_figure",
]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    _plt().close(fig)
    return path


def validation_figure(table: pd.DataFrame, record: pd.DataFrame, path: Path) -> Path:
    """Figure 2: X, F and the NNFM(0) estimates, and the modelling errors.

    Parameters
    ----------
    table : DataFrame
        :func:`nnfdi.workflows.residual_table` of the record (``X_hat_0`` ...).
    record : DataFrame
        The fault-free record (``t, X, F``).
    path : Path
        PNG file.
    """
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    t = table["t"].to_numpy()
    for k, col in enumerate(("X", "F")):
        ax[0, k].plot(t, record[col].to_numpy(), label=col, lw=1.2)
        ax[0, k].plot(t, table[f"{col}_hat_0"].to_numpy(), "--", label=f"{col}' (NNFM(0))", lw=1)
        ax[0, k].legend(loc="upper right")
        ax[0, k].set_title(f"({'ac'[k]}) {col} and estimate")
        ax[1, k].plot(t, table[f"r{col}_0"].to_numpy(), lw=0.8)
        ax[1, k].set_title(f"({'bd'[k]}) error {col} - {col}'")
        ax[1, k].set_xlabel("time (s)")
    fig.tight_layout()
    return _save(fig, path)


#: Line styles of the models in the showcase figures: the true fault and the diagnosis's
#: winner stand out, NNFM(0) is black, every other model grey.
_TRUE = {"color": "tab:blue", "lw": 1.8}
_WINNER = {"color": "tab:orange", "lw": 1.5}
_FREE = {"color": "k", "lw": 0.8}
_OTHER = {"color": "0.72", "lw": 0.6}


def _line_style(label, fault, winner):
    """Style and legend label of a model's line (other models share one legend entry)."""
    if label == fault:
        return _TRUE, f"{label} (true fault)"
    if label == winner:
        return _WINNER, f"{label} (most probable at the end, by the isolation vote)"
    if label == "fault-free":
        return _FREE, label
    return _OTHER, "other candidates"


def _plot_models(ax, t, samples, keys_labels, fault, winner):
    """Lines of the models, others first so that the highlighted ones are drawn on top."""
    seen = set()
    order = sorted(keys_labels, key=lambda kl: (kl[1] in (fault, winner, "fault-free"), kl[1]))
    for key, lab in order:
        if key not in samples:
            continue
        style, name = _line_style(lab, fault, winner)
        ax.plot(t, samples[key].to_numpy(dtype=float), **style,
                label=None if name in seen else name)  # fmt: skip
        seen.add(name)


def residual_figure(
    samples: pd.DataFrame,
    labels: list[str],
    thresholds,
    title: str,
    path: Path,
    fault: str | None = None,
    winner: str | None = None,
) -> Path:
    """Figures 8, 10, 13: residuals r_1i, r_2i of a group with the thresholds.

    Parameters
    ----------
    samples : DataFrame
        Per-sample frame of a showcase run (columns ``rX_<label>``, ``rF_<label>``).
    labels : list of str
        Models to show.
    thresholds : sequence of float
        S_X0, S_F0.
    title : str
    path : Path
    fault, winner : str, optional
        The true fault and the most probable one at the end, drawn in colour;
        the other models are grey.
    """
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t = samples["t"].to_numpy()
    for k, (col, s) in enumerate(zip(("X", "F"), thresholds, strict=True)):
        _plot_models(ax[k], t, samples, [(f"r{col}_{lab}", lab) for lab in labels], fault, winner)
        ax[k].axhline(s, color="r", ls="--", lw=1)
        ax[k].axhline(-s, color="r", ls="--", lw=1)
        ax[k].set_ylabel(f"r_{k + 1}i ({col})")
        lim = 8 * s
        ax[k].set_ylim(-lim, lim)
    ax[0].legend(ncol=4, fontsize=8, loc="upper left")
    ax[0].set_title(title)
    ax[1].set_xlabel("time (s)")
    fig.tight_layout()
    return _save(fig, path)


def probability_figure(
    samples: pd.DataFrame,
    labels: list[str],
    fault: str,
    title: str,
    path: Path,
    winner: str | None = None,
) -> Path:
    """Figures 9, 12, 14: P_i(t, 50, tau) of the candidates and CF(t, 50, tau).

    The true fault and ``winner`` (the most probable at the end) are drawn in
    colour, the other candidates grey.
    """
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t = samples["t"].to_numpy()
    shown = [
        (f"P_{lab}", lab)
        for lab in labels
        if f"P_{lab}" in samples and np.isfinite(samples[f"P_{lab}"].to_numpy(dtype=float)).any()
    ]
    _plot_models(ax[0], t, samples, shown, fault, winner)
    ax[0].set_ylabel("probability")
    ax[0].set_ylim(-0.02, 1.02)
    if ax[0].get_legend_handles_labels()[0]:
        ax[0].legend(ncol=4, fontsize=8, loc="upper left")
    else:
        ax[0].text(
            0.5, 0.5, "no probabilities (not detected)", ha="center", transform=ax[0].transAxes
        )
    ax[0].set_title(title)
    ax[1].plot(t, samples["CF"].to_numpy(dtype=float), "k", lw=0.8)
    # CF is 0 where the vote keeps a fault that is not the sample's leader
    ax[1].set_ylabel("confidence factor\n(0 where the vote overrules)")
    ax[1].set_ylim(-0.02, 1.02)
    ax[1].set_xlabel("time (s)")
    fig.tight_layout()
    return _save(fig, path)


def trajectory_figure(
    samples: pd.DataFrame, labels: list[str], fault: str, title: str, path: Path
) -> Path:
    """Figure 11: trajectories of the models in the (rho_1, rho_2) plane (T = 50 s)."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 5))
    for lab in labels:
        k1, k2 = f"rho1_{lab}", f"rho2_{lab}"
        if k1 not in samples:
            continue
        x, y = samples[k1].to_numpy(dtype=float), samples[k2].to_numpy(dtype=float)
        ax[0].plot(x, y, lw=2 if lab == fault else 0.7, label=lab)
        if lab == fault:
            ax[1].plot(x, y, lw=1)
    ax[0].set_xlabel("rho_1 (X)")
    ax[0].set_ylabel("rho_2 (F)")
    ax[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    ax[1].set_xlabel("rho_1 (X)")
    ax[1].set_ylabel("rho_2 (F)")
    ax[1].set_title(f"detail: NNFM({fault[1:]})")
    fig.tight_layout()
    return _save(fig, path)


def heatmap_figure(indices: pd.DataFrame, path: Path) -> Path:
    """Heat map of the scenarios: true detection and isolation rates per method and noise."""
    plt = _plt()
    cols = []
    data = {}
    for (noise, method), g in indices.groupby(["noise", "method"], sort=False):
        g = g.set_index("scenario")
        for idx in ("r_td", "r_ti"):
            name = f"{idx} {method[:5]} {noise}"
            cols.append(name)
            data[name] = g[idx].astype(float)
    frame = pd.DataFrame(data)[cols] if cols else pd.DataFrame()
    fig, ax = plt.subplots(figsize=(8, max(3, 0.22 * len(frame) + 1.5)))
    if len(frame):
        values = np.ma.masked_invalid(frame.to_numpy(dtype=float))
        cmap = plt.get_cmap("viridis").with_extremes(bad="lightgrey")
        im = ax.imshow(values, aspect="auto", cmap=cmap, vmin=0, vmax=1)
        ax.set_yticks(range(len(frame)), frame.index, fontsize=7)
        ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right", fontsize=8)
        fig.colorbar(im, ax=ax, label="rate (grey: undefined)")
    ax.set_title("Step-I scenarios: true detection / isolation rates")
    fig.tight_layout()
    return _save(fig, path)


def strength_sweep_figure(sweep: pd.DataFrame, path: Path) -> Path:
    """Estimated against true strength per fault, from a strength sweep.

    One panel per fault: the estimate of the most probable fault at the end
    of each run with its interval where that fault is the true one, a cross
    at the bottom where the diagnosis named another fault.
    """
    plt = _plt()
    faults = list(dict.fromkeys(sweep["fault"]))
    cols = min(5, len(faults))
    nrows = -(-len(faults) // cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(2.6 * cols, 2.3 * nrows), sharex=True, sharey=True, squeeze=False
    )
    for ax, label in zip(axes.ravel(), faults, strict=False):
        part = sweep[sweep["fault"] == label]
        right = part["right"].to_numpy(dtype=bool)
        true = part["strength"].to_numpy(dtype=float)
        est = part["strength_estimate"].to_numpy(dtype=float)
        low = part["strength_low"].to_numpy(dtype=float)
        high = part["strength_high"].to_numpy(dtype=float)
        ax.plot([0, 1], [0, 1], color="0.75", lw=1)
        yerr = [est[right] - low[right], high[right] - est[right]]
        ax.errorbar(true[right], est[right], yerr=yerr, fmt="o", ms=3, color="C0", lw=0.8)
        ax.plot(true[~right], np.full((~right).sum(), 0.02), "x", color="C3", ms=4)
        ax.set_title(f"{label}: {right.mean():.0%} right", fontsize=9)
        ax.set_xlim(0, 1.05)
        ax.set_ylim(0, 1.05)
    for ax in axes.ravel()[len(faults) :]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("true strength")
    for ax in axes[:, 0]:
        ax.set_ylabel("estimate")
    fig.suptitle("Strength of the most probable fault at the end (x: another fault named)")
    return _save(fig, path)
