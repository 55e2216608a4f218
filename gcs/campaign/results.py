"""A campaign's results folder: one atomic part per finished flight, assembled into ``flights.parquet``.

``DIR/campaign.json`` names the campaign and its fingerprint (everything
that decides the flights).  Each flight, once finished, is written to
``DIR/parts/NNNNNN.parquet`` through a temporary file and a rename, so a
part is either whole or absent: a killed sweep loses only the flights in
progress, and ``--resume`` flies exactly the flights without a part.
``flights.parquet`` (one row per flight, sorted by flight index) is
assembled from the parts at the end and on Ctrl-C.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from mission.campaign import LoadedCampaign

from ..results.output import OutputError, write_atomic, write_json
from .flight import DERIVED, HEADLINE

STATUS = {"flown": "the flight was flown", "invalid": "the sampled mission fails gcs check: not flown (problem says why)",
          "error": "the flight raised an error (problem holds it)"}
PARTS = "parts"
MANIFEST = "campaign.json"
FLIGHTS = "flights.parquet"


def schema(campaign: LoadedCampaign) -> pa.Schema:
    """Columns of ``flights.parquet``: flight, seed, status, problem, the parameters, the metrics."""
    fields = [pa.field("flight", pa.int64()), pa.field("seed", pa.int64()), pa.field("status", pa.string()),
              pa.field("problem", pa.string())]
    fields += [pa.field(c, pa.float64()) for c in campaign.columns]
    fields += [pa.field(k, pa.float64()) for k in HEADLINE]
    fields += [pa.field("barrier_m", pa.float64()), pa.field("duration_s", pa.float64()),
               pa.field("complete", pa.bool_()), pa.field("failed", pa.bool_())]
    return pa.schema(fields)


def table(rows: list[dict], schema: pa.Schema) -> pa.Table:
    """Rows (dicts; a missing key is null) as a table of ``schema``."""
    return pa.Table.from_pylist([{f.name: r.get(f.name) for f in schema} for r in rows], schema=schema)


def _parquet_bytes(tab: pa.Table) -> bytes:
    sink = io.BytesIO()
    pq.write_table(tab, sink)
    return sink.getvalue()


class Store:
    """The results folder of one campaign; see the module docstring.

    Raises OutputError if ``out`` holds another campaign's results, or any results without ``resume``.
    """

    def __init__(self, out: Path, campaign: LoadedCampaign, resume: bool):
        self.out, self.campaign = Path(out), campaign
        self.schema = schema(campaign)
        self.parts = self.out / PARTS
        manifest = self.out / MANIFEST
        if self.out.exists() and not self.out.is_dir():
            raise OutputError(f"--out {self.out}: is a file, not a folder")
        if manifest.exists():
            theirs = json.loads(manifest.read_text(encoding="utf-8"))
            if not resume:
                raise OutputError(f"--out {self.out}: holds the results of campaign {theirs.get('name')!r}; "
                                  "pass --resume to fly what is missing, or choose another folder")
            if theirs.get("fingerprint") != campaign.fingerprint():
                raise OutputError(f"--out {self.out}: holds the results of a different campaign "
                                  f"({theirs.get('campaign')}, fingerprint {theirs.get('fingerprint')}); "
                                  "--resume continues only the same campaign")
        elif self.out.exists() and any(self.out.iterdir()):
            raise OutputError(f"--out {self.out}: is a folder that holds other files, not a campaign's results")
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"--out {self.out}: cannot be created: {exc.strerror}") from None
        for tmp in self.parts.glob(".*.tmp"):  # a part being written when the sweep was killed
            tmp.unlink(missing_ok=True)
        write_json(manifest, {"name": campaign.spec.name, "campaign": campaign.file,
                              "mission": campaign.mission_file, "fingerprint": campaign.fingerprint()})

    def part(self, index: int) -> Path:
        return self.parts / f"{index:06d}.parquet"

    def done(self) -> dict[int, dict]:
        """The rows of every flight already written, by flight index."""
        rows = {}
        for path in sorted(self.parts.glob("[0-9]*.parquet")):
            for row in pq.read_table(path, schema=self.schema).to_pylist():
                rows[row["flight"]] = row
        return rows

    def write(self, row: dict) -> None:
        """Write one finished flight's part, atomically."""
        write_atomic(self.part(row["flight"]), _parquet_bytes(table([row], self.schema)))

    def assemble(self, rows: dict[int, dict]) -> pa.Table:
        """Write ``flights.parquet`` of these rows, in flight order, atomically; return it."""
        tab = table([rows[i] for i in sorted(rows)], self.schema)
        write_atomic(self.out / FLIGHTS, _parquet_bytes(tab))
        return tab


def columns_doc(campaign: LoadedCampaign) -> dict[str, str]:
    """What each column of ``flights.parquet`` holds."""
    doc = {"flight": "flight index, 0-based", "seed": "the flight's run.seed (its random inputs and link faults)",
           "status": "; ".join(f"{k}: {v}" for k, v in STATUS.items()),
           "problem": "why the flight was not flown, or its error"}
    for dim in campaign.dimensions:
        par = campaign.spec.parameters[dim.parameter]
        what = "offset added to" if par.mode == "add" else "value of"
        doc[dim.column] = f"{par.distribution.kind} draw: {what} {', '.join(dim.leaves)}"
    return doc | HEADLINE | DERIVED
