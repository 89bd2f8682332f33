"""Regenerate the shipped singular-set catalogue of the paper's arm (sph4_env/data/singular_catalogue.json).

Run after changing the analysis (sph4_env/rank_deficiency.py) or the paper arm's numbers
(sph4_env/arm.py); tests/test_singular.py fails until the shipped file matches a fresh derivation.

    python scripts/generate_catalogue.py
"""

from __future__ import annotations

from sph4_env.singular import catalogue, write_shipped_catalogue


def main() -> None:
    path = write_shipped_catalogue()
    catalogue.cache_clear()
    cat = catalogue()
    print(f"wrote {path}: {len(cat)} sets, {len(cat.minimal_sets())} not implied by another")


if __name__ == "__main__":
    main()
