"""`make demo`: run studies/paper_reproduction.yaml and show where its report is."""
import os
import sys

from dobtune.cli import main as cli_main

STUDY = os.path.join("studies", "paper_reproduction.yaml")


def main(argv=None):
    args = list(argv if argv is not None else sys.argv[1:])
    code = cli_main(["run", STUDY, *args])
    table = os.path.join("results", "paper_reproduction", "report", "comparison.md")
    if code == 0 and os.path.exists(table):
        from dobtune.report import load_results
        from dobtune.report.tables import decision_text

        print()  # the decision columns, at most 100 characters wide (the report files hold every column)
        print(decision_text(load_results(os.path.dirname(os.path.dirname(table)))))
        print(f"full report (tables in CSV, Markdown, LaTeX, JSON; figures in PNG and PDF): "
              f"{os.path.dirname(table)}/")
    return code


if __name__ == "__main__":
    sys.exit(main())
