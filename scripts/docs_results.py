"""Write the docs' results pages from an existing ``dpf-gym compare`` output folder.

    python scripts/docs_results.py OUT [--docs docs] [--readme README.md | --no-readme]
        [--commit SHA] [--no-index]

Writes ``DOCS/results/<env>.md`` for every env of the run (and copies its figures), the
overview ``DOCS/results/index.md``, and the headline table of the README (between the
``<!-- headline:start -->`` and ``<!-- headline:end -->`` lines). Each page states the
command, the split, the seeds and the commit that produced it; ``--commit`` names that
commit when the folder was made at another one than the checkout's. Run the default
``dpf-gym compare`` folder last (or the others with ``--no-index``): the overview and the
README's headline come from the folder given last.
"""

from __future__ import annotations

import argparse
import sys

from dpf_gym.evaluation.docs_pages import DocsPagesError, write_results_pages


def main(argv: list[str] | None = None) -> int:
    """Parse the options, write the pages, print what was written; 2 on a bad folder."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", metavar="OUT", help="a folder written by dpf-gym compare --out")
    parser.add_argument("--docs", default="docs", help="the docs folder (default docs)")
    parser.add_argument(
        "--readme", default="README.md", help="the README whose headline is rewritten"
    )
    parser.add_argument("--no-readme", action="store_true", help="leave the README alone")
    parser.add_argument("--commit", help="the commit that produced OUT (default: this checkout's)")
    parser.add_argument("--no-index", action="store_true", help="leave results/index.md alone")
    args = parser.parse_args(argv)
    try:
        written = write_results_pages(
            args.out,
            args.docs,
            readme=None if args.no_readme else args.readme,
            commit=args.commit,
            index=not args.no_index,
        )
    except (DocsPagesError, OSError) as error:
        print(f"docs_results: error: {error}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
