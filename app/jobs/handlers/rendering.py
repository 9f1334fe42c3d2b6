"""The report and figures of a job, as artefacts to store (both job kinds render them)."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

from app.jobs.output import ArtefactData


def render_artefacts(document, checkpoint: Callable[[], None] = lambda: None) -> list[ArtefactData]:
    """The PDF report and the PNG figures of a ReportInput, from one set of figures;
    ``checkpoint`` runs between the two."""
    from app.reports import report_figures, write_pdf, write_pngs

    figures = report_figures(document)
    with tempfile.TemporaryDirectory() as folder:
        pdf = Path(folder) / "report.pdf"
        write_pdf(document, pdf, figures)
        artefacts = [ArtefactData("report.pdf", "application/pdf", pdf.read_bytes())]
        checkpoint()
        for png in write_pngs(document, Path(folder) / "figures", figures):
            artefacts.append(ArtefactData(f"{png.stem}.png", "image/png", png.read_bytes()))
    return artefacts
