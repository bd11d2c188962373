"""Figure of the static FE catenary: k(x) and w(x) of both SYT catenaries over one span.

    python -m plant_server.validation.static_plot [output.png]

writes docs/img/static_stiffness.png by default (matplotlib, Agg backend).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from plant_server.models.fe.static import known_catenaries, static_catenary

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "docs" / "img" / "static_stiffness.png"


def main(argv: list[str] | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else DEFAULT_OUT
    names = known_catenaries()
    fig, axes = plt.subplots(2, len(names), figsize=(5.5 * len(names), 6.5), sharex="col", squeeze=False)
    for col, name in enumerate(names):
        cat = static_catenary(name)
        drop = np.asarray(cat.params["dropper_positions"])
        ax_k, ax_w = axes[0, col], axes[1, col]
        ax_k.plot(cat.x, cat.k, color="C0", lw=1.5)
        ax_k.axhline(cat.k_mean, color="C0", ls=":", lw=1, label=f"mean {cat.k_mean:.0f} N/m")
        est = 4.0 * (cat.params["contact_tension"] + cat.params["messenger_tension"]) / cat.span
        ax_k.axhline(est, color="0.4", ls="--", lw=1, label=f"4(Tc+Tm)/L = {est:.0f} N/m")
        ax_k.set_title(f"{name}: static stiffness (variation {cat.variation:.2f})")
        ax_k.set_ylabel("k [N/m]")
        ax_k.legend(loc="upper center", fontsize=8)
        ax_w.plot(cat.x, 1e3 * cat.w, color="C3", lw=1.5)
        ax_w.plot(drop, 1e3 * cat.w_at(drop), "o", color="C3", ms=4, label="dropper points")
        ax_w.set_title(f"{name}: pre-sag (mid-span sag {1e3 * cat.params['presag']:.1f} mm)")
        ax_w.set_ylabel("w [mm]")
        ax_w.set_xlabel("x from support [m]")
        ax_w.legend(loc="upper center", fontsize=8)
        for ax in (ax_k, ax_w):
            for xd in drop:
                ax.axvline(xd, color="0.85", lw=0.8, zorder=0)
            ax.set_xlim(0.0, cat.span)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main())
