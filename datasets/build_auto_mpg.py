"""Write ``datasets/auto-mpg/auto-mpg.csv`` from the copy of the UCI Auto MPG data that the
``vega_datasets`` package ships (its ``cars`` table; offline, no download).

The 406 rows are kept in their order, missing values included (8 without MPG, 6 without
horsepower): ``auto-mpg.data.toml`` drops them when the log is read (392 rows left) and splits
as MATLAB's ``tunefis`` example does: odd rows train, even rows validate. Run from the
checkout (needs ``pip install vega_datasets``)::

    python datasets/build_auto_mpg.py
"""

from __future__ import annotations

from pathlib import Path

OUT = Path(__file__).resolve().parent / "auto-mpg" / "auto-mpg.csv"
COLUMNS = {
    "Name": "name",
    "Miles_per_Gallon": "mpg",
    "Cylinders": "cylinders",
    "Displacement": "displacement",
    "Horsepower": "horsepower",
    "Weight_in_lbs": "weight",
    "Acceleration": "acceleration",
    "Year": "year",
    "Origin": "origin",
}


def main() -> None:
    from vega_datasets import data

    df = data.cars().rename(columns=COLUMNS)[list(COLUMNS.values())]
    df["year"] = df["year"].dt.year if hasattr(df["year"], "dt") else df["year"]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(OUT, index=False, lineterminator="\n")
    print(f"wrote {OUT} ({len(df)} rows)")


if __name__ == "__main__":
    main()
