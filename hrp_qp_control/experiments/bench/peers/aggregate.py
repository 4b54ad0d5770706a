"""How a peer's repeats make its figures, shared by the peer scripts (outside the package) and the
runner (in it): standard library only, so that both can import it."""

from __future__ import annotations

import statistics


def over_repeats(repeats: list[dict], **identity) -> dict:
    """Headline median/p99 (and the CPU median, where every repeat has one) are the medians over
    repeats; the metrics those of the worst repeat. `identity`: the keys that name the run."""
    out = {**identity, "repeats": repeats}
    for key in ("median_us", "p99_us", "cpu_median_us"):
        if all(key in r for r in repeats):
            out[key] = float(statistics.median(r[key] for r in repeats))
    out.update(
        steps=min(r["steps"] for r in repeats),
        com_rms_m=max(r["com_rms_m"] for r in repeats),
        hands_rms_m=max(r["hands_rms_m"] for r in repeats),
        fell=any(r["fell"] for r in repeats),
    )
    return out
