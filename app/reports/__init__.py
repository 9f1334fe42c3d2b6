"""PNG and PDF reports of an analysed signal (matplotlib object API, Agg, no pyplot)."""

from app.reports.document import ReportInput, report_figures, report_for_simulation, write_pdf, write_pngs

__all__ = ["ReportInput", "report_figures", "report_for_simulation", "write_pdf", "write_pngs"]
