"""Tables and figures from a study's stored results (placeholder until the report lands)."""
import os


def write_report(directory):
    os.makedirs(os.path.join(directory, "report"), exist_ok=True)
    return []
