"""Report figures, drawn with matplotlib's object API on the Agg canvas (no pyplot state).

Each function takes arrays and plain values and returns a :class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

import re
import textwrap

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from app.analysis.analyze import Analysis

# The shaft's brown, not grey: drawn faintly beside BPFI's blue, a grey could not be told from it.
FAMILY_COLOURS = {"BPFO": "tab:red", "BPFI": "tab:blue", "2xBSF": "tab:green", "BSF": "tab:olive",
                  "FTF": "tab:purple", "shaft": "tab:brown"}
# The characteristic frequencies as the pages name them (the result's JSON keeps its keys).
FREQUENCY_NAMES = {"shaft": "shaft", "bpfo": "BPFO", "bpfi": "BPFI", "bsf": "BSF", "ftf": "FTF", "edf": "2xBSF"}


def harmonic_label(family: str, order: int) -> str:
    """A family's n-th harmonic as a line label: 3×BPFO; for 2xBSF the multiple of BSF it is
    (its 1st harmonic 2×BSF, its 2nd 4×BSF), not "1×2xBSF"."""
    return f"{2 * order}×BSF" if family == "2xBSF" else f"{order}×{family}"
SIZE = (11.69, 8.27)  # inches: A4 landscape, as every report page; at 100 dpi a 1169 x 827 PNG


def envelope_for_display(t: np.ndarray, x: np.ndarray, columns: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of ``x`` in each of ``columns`` blocks, interleaved: at screen resolution the
    same picture as all the points (a waveform display's envelope), at a fraction of the cost."""
    if x.size <= 2 * columns:
        return t, x
    block = x.size // columns
    n = block * columns
    shaped = x[:n].reshape(columns, block)
    lows, highs = shaped.argmin(axis=1), shaped.argmax(axis=1)
    first = np.minimum(lows, highs) + np.arange(columns) * block
    second = np.maximum(lows, highs) + np.arange(columns) * block
    index = np.column_stack([first, second]).ravel()
    return t[index], x[index]


def tex_unit(unit: str) -> str:
    """A unit for mathtext: m/s^2 as m/s², N m as N·m."""
    return unit.replace("^2", "$^2$").replace("^3", "$^3$").replace("N m", "N·m")


def math_text(text: str) -> str:
    """Plain analysis text for a page: the sidebands' ±f_r and ±FTF as mathtext."""
    return text.replace("±f_r", "$\\pm f_r$").replace("±FTF", "$\\pm$FTF")


def wrap(text: str, width: int, **kwargs) -> list[str]:
    """``textwrap.wrap`` that never breaks inside ``$...$``: a line holding one ``$`` of a pair
    is printed raw, its math and every other on it (``m/s$^2$``) included."""
    protected = re.sub(r"\$[^$]*\$", lambda m: m.group(0).replace(" ", "\u00a0"), text)  # not a break point
    return [line.replace("\u00a0", " ") for line in textwrap.wrap(protected, width, **kwargs)]


def _new(rows: int = 1, cols: int = 1, **kwargs):
    fig = Figure(figsize=SIZE, layout="constrained")
    return fig, fig.subplots(rows, cols, **kwargs)


def time_trace_figure(t: np.ndarray, x: np.ndarray, channel: str, unit: str, period: float | None,
                      crossing: float | None = None) -> Figure:
    """The whole record, a zoom on about four fault periods (or 50 ms), and one impact event at its
    own time scale: the largest impact away from the record's ends, over four times ``crossing``
    (s, the time a ball takes to cross the defect, where it is known) so that a rectangular
    defect's entry and exit show as the two impulses they are, else over half a fault period."""
    fig, (whole, zoom, event) = _new(3, 1)
    label = f"{channel} [{tex_unit(unit)}]"
    whole.plot(*envelope_for_display(t, x), lw=0.4, color="tab:blue")
    whole.set(title=f"{channel}: whole record", xlabel="time [s]", ylabel=label)
    inner = (t >= t[0] + (period or 0)) & (t <= t[-1] - (period or 0))
    if not inner.any():
        inner = np.ones_like(t, dtype=bool)
    centre = t[inner][np.argmax(np.abs(x[inner]))]
    one = 4 * crossing + 0.002 if crossing else (0.5 * period if period else 0.0125)
    for ax, span, lead, what in ((zoom, 4 * period if period else 0.05, 0.5, "four fault periods around the largest impact"),
                                 (event, one, 0.3, "one impact event: the ball's entry into the defect and its exit"
                                  if crossing else "one impact event")):
        start = min(max(t[0], centre - lead * span), max(t[0], t[-1] - span))
        window = (t >= start) & (t <= start + span)
        ax.plot(1e3 * t[window], x[window], lw=0.7, color="tab:blue")
        ax.set(title=f"{what} ({f'{span:.3g} s' if span >= 1 else f'{1e3 * span:.3g} ms'})", xlabel="time [ms]",
               ylabel=label)
    for ax in (whole, zoom, event):
        ax.grid(alpha=0.3)
    return fig


def operating_figure(t: np.ndarray, omega: np.ndarray | None, load: np.ndarray | None,
                     commanded_hz: float | None = None, commanded_n: float | None = None) -> Figure:
    """Shaft speed (Hz) and radial load (kN) against time, each beside its commanded value."""
    fig, (speed_ax, load_ax) = _new(2, 1, sharex=True)
    if omega is not None:
        speed_ax.plot(t, omega / (2 * np.pi), color="tab:blue", lw=1.0, label="measured")
    if commanded_hz is not None:
        speed_ax.axhline(commanded_hz, color="0.3", ls="--", lw=1.0, label=f"commanded {commanded_hz:g} Hz")
    speed_ax.set(title="operating point", ylabel="shaft speed [Hz]")
    if load is not None:
        load_ax.plot(t, load / 1e3, color="tab:red", lw=1.0, label="measured")
    if commanded_n is not None:
        load_ax.axhline(commanded_n / 1e3, color="0.3", ls="--", lw=1.0, label=f"commanded {commanded_n / 1e3:g} kN")
    load_ax.set(xlabel="time [s]", ylabel="radial load [kN]")
    for ax in (speed_ax, load_ax):
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)  # 29.95 Hz, not 1e-6 + 2.995e1
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower right", fontsize=8)
    return fig


def spectrum_figure(freqs: np.ndarray, amplitude: np.ndarray, band: tuple[float, float], unit: str) -> Figure:
    """Amplitude spectrum (log scale) with the demodulation band shaded."""
    fig, ax = _new()
    positive = np.maximum(amplitude, np.max(amplitude) * 1e-9)
    block = max(1, positive.size // 3000)  # peak hold over blocks of bins, as an analyser shows it
    n = positive.size // block * block
    ax.semilogy(freqs[:n:block] / 1e3, positive[:n].reshape(-1, block).max(axis=1), lw=0.6, color="k",
                label=f"peak hold over {block} bins ({block * (freqs[1] - freqs[0]):.2g} Hz)")
    ax.axvspan(band[0] / 1e3, band[1] / 1e3, color="tab:orange", alpha=0.25,
               label=f"demodulation band {band[0] / 1e3:.2f}-{band[1] / 1e3:.2f} kHz")
    ax.set(title="amplitude spectrum", xlabel="frequency [kHz]", ylabel=f"amplitude [{tex_unit(unit)}]")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3, which="both")
    return fig


def kurtogram_figure(analysis: Analysis) -> Figure:
    """Spectral kurtosis of every band of every level, one flat block per band; the bands that
    were not candidates hatched, the colour scale set by the candidates alone, the chosen band
    outlined."""
    k = analysis.kurtogram
    assert k is not None, "drawn only for an analysis that ran the kurtogram"
    fig, ax = _new()
    candidates = k.candidates or [np.ones(row.size, bool) for row in k.kurtosis]
    # A non-candidate's SK (a narrow band at a high level, often the largest) would flatten every
    # candidate into one colour: the scale is the candidates'.
    top = max(1e-9, max(float(row[chosen].max()) for row, chosen in zip(k.kurtosis, candidates) if chosen.any()))
    norm = Normalize(vmin=0, vmax=top)
    mesh = None
    for i, (row, chosen) in enumerate(zip(k.kurtosis, candidates)):
        edges = np.linspace(0, k.fs / 2e3, row.size + 1)
        mesh = ax.pcolormesh(edges, [i - 0.5, i + 0.5], np.maximum(row, 0)[None, :], cmap="viridis", norm=norm,
                             shading="flat")
        for j in np.flatnonzero(~chosen):
            ax.add_patch(Rectangle((edges[j], i - 0.5), edges[j + 1] - edges[j], 1.0, facecolor="none",
                                   edgecolor="white", hatch="//", lw=0))
    ax.set_ylim(len(k.levels) - 0.5, -0.5)
    ax.set_xlim(0, k.fs / 2e3)
    ax.set_yticks(range(len(k.levels)), [f"{lv:g}" for lv in k.levels])
    narrow = f"narrower than {k.min_bandwidth:.0f} Hz (twice the highest modulation), or " if k.min_bandwidth else ""
    ax.add_patch(Rectangle((0, 0), 0, 0, facecolor="none", edgecolor="0.3", hatch="//", lw=0,
                           label=f"not a candidate: {narrow}reaching into the anti-aliasing transition band"))
    ax.legend(loc="lower left", fontsize=8)
    low, high = k.band
    chosen_row = list(k.levels).index(k.level)
    ax.add_patch(Rectangle((low / 1e3, chosen_row - 0.5), (high - low) / 1e3, 1.0, fill=False, edgecolor="red", lw=2))
    ax.set(title=f"fast kurtogram: the chosen band has the largest spectral kurtosis among the candidates, "
                 f"{k.max_kurtosis:.2f}\nlevel {k.level:g}, centre {(low + high) / 2e3:.3f} kHz, width "
                 f"{(high - low) / 1e3:.3f} kHz ({low / 1e3:.2f}-{high / 1e3:.2f} kHz)",
           xlabel="frequency [kHz]", ylabel="level $k$ (bands $f_s / 2^{k+1}$ wide)")
    fig.colorbar(mesh, ax=ax, label="spectral kurtosis [-] (scale: the candidate bands)", extend="max")
    return fig


def ses_figure(analysis: Analysis, unit: str = "") -> Figure:
    """Squared envelope spectrum: the diagnosed family's harmonics (dashed, labelled), sidebands
    (dotted) and detected peaks (markers) drawn boldly, the other defect families faintly."""
    fig, ax = _new()
    order = analysis.domain == "order"
    x, y = analysis.spectrum_x, analysis.spectrum
    emphasis = analysis.diagnosis.family
    defect = [analysis.family(name) for name in ("BPFO", "BPFI", "2xBSF") if analysis.family(name).resolvable]
    short = [name for name in ("BPFO", "BPFI", "2xBSF") if not analysis.family(name).resolvable]
    top = 1.08 * max(line.expected for f in defect for line in f.lines)
    keep = (x > 0) & (x <= top)
    ax.plot(x[keep], y[keep], lw=0.7, color="k", label="SES")
    peak = y[keep].max()
    context_families = [analysis.family(name) for name in ("FTF", "shaft") if analysis.family(name).resolvable]
    for family in defect + context_families:
        colour = FAMILY_COLOURS[family.name]
        bold = family.name == emphasis or (emphasis is None and family in defect)
        context = family.name in ("FTF", "shaft")
        for line in family.lines:
            if line.offset and not bold:
                continue
            if context and line.order > 3:
                continue
            ax.axvline(line.expected, color=colour, ls="--" if line.offset == 0 else ":",
                       lw=1.1 if bold else 0.7, alpha=0.9 if bold else 0.35)
            if bold and line.offset == 0:
                ax.text(line.expected, peak * 1.03, harmonic_label(family.name, line.order), color=colour, fontsize=8,
                        rotation=90, ha="right", va="bottom")
            if bold and line.detected:
                ax.plot(line.found, line.amplitude, "o" if line.offset == 0 else "v", color=colour, ms=6,
                        mfc=colour if line.offset == 0 else "none")
        base = f"{family.base:.3f}" + (" orders" if order else " Hz")
        side = f", {math_text(family.sideband_label)} sidebands dotted" if bold and family.sideband_label else ""
        ax.plot([], [], color=colour, ls="--", alpha=0.9 if bold else 0.4, label=f"{family.name} {base}{side}")
    for name in short:
        ax.plot([], [], color=FAMILY_COLOURS[name], ls="--", alpha=0.4, label=f"{name}: record too short")
    if emphasis:
        ax.plot([], [], "o", color="k", ms=5, label="detected harmonic")
        if analysis.family(emphasis).sideband_label:
            ax.plot([], [], "v", color="k", mfc="none", ms=5, label="detected sideband")
    ax.set_ylim(0, peak * 1.3)
    d = analysis.diagnosis
    ax.set(xlabel="order of shaft speed" if order else "frequency [Hz]",
           ylabel=f"squared envelope amplitude [({tex_unit(unit)})$^2$]" if unit else "squared envelope amplitude",
           title=f"squared envelope spectrum, band {analysis.band[0] / 1e3:.2f}-{analysis.band[1] / 1e3:.2f} kHz; "
                 f"diagnosis: {d.label} (probability {d.confidence:.2f})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _in_orders(analysis: Analysis) -> tuple[np.ndarray, np.ndarray]:
    x = analysis.spectrum_x if analysis.domain == "order" else analysis.spectrum_x / analysis.speed_hz
    return x, analysis.spectrum


def ses_comparison_figure(measured: Analysis, simulated: Analysis, measured_label: str,
                          simulated_label: str) -> Figure:
    """Measured and simulated squared envelope spectra on one axis of shaft orders, each scaled to
    its own maximum (their units and levels differ), with the defect families' orders marked."""
    fig, ax = _new()
    orders = measured.frequencies.orders() if measured.domain == "frequency" else measured.frequencies
    names = {"BPFO": orders.bpfo, "BPFI": orders.bpfi, "2xBSF": 2 * orders.bsf}
    top = 5.3 * max(names.values())
    for analysis, label, colour, width in ((measured, measured_label, "k", 0.8),
                                           (simulated, simulated_label, "tab:orange", 0.8)):
        x, y = _in_orders(analysis)
        keep = (x > 0.2) & (x <= top)
        ax.plot(x[keep], y[keep] / y[keep].max(), lw=width, color=colour, alpha=0.85, label=label)
    for name, order in names.items():
        for k in range(1, 6):
            ax.axvline(k * order, color=FAMILY_COLOURS[name], ls="--", lw=0.8, alpha=0.6)
        ax.plot([], [], color=FAMILY_COLOURS[name], ls="--", label=f"{name} harmonics, {order:.3f} orders")
    ax.set(xlim=(0, top), ylim=(0, 1.1), xlabel="order of shaft speed",
           ylabel="squared envelope amplitude / its maximum [-]",
           title=f"measured ({measured.speed_hz:.2f} Hz, diagnosis {measured.diagnosis.label}) against simulated "
                 f"({simulated.speed_hz:.2f} Hz, diagnosis {simulated.diagnosis.label})")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    return fig
