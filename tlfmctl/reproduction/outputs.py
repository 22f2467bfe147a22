"""What a reproduction writes and checks against: the output folder with its manifest
(never a user's file overwritten unasked), the figures' names, and the paper's numbers."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from .. import __version__
from .._files import write_text
from ..plots import FIGURES
from ..studies import PAPER_TIP_CLAIMS


MANIFEST = ".tlfmctl-reproduce.json"
"""File in the output folder listing what `reproduce` wrote there, with SHA-256 hashes."""


PARAMS_FILE = "identified_params.json"
"""The arm `rig_report` stands on (the stored identified arm, or with ``refit`` the new
fit), written as a `TLFMParams.to_file` file with its provenance: ``tlfmctl ... --params
out/identified_params.json`` uses it."""


INTEGRATION_CHECK = {"rtol": 1e-7, "atol": 1e-11}
"""Tolerances of the reference run the default composite run is checked against."""


PAPER_CLAIMS = {
    "settling_time_s": 2.0,
    "max_abs_tip_deflection_after_2s_m": PAPER_TIP_CLAIMS,
    "torque_range_Nm": ((-35.0, 10.0), (-15.0, 1.0)),
    "lambda": 11.8095,
}
"""What the paper's Section 5 claims for the composite controller."""


PAPER_K = np.array([
    [-0.164, 14.081, 30.513, 49.255, 3.045, -0.405, 0.222, -4.960],
    [0.166, -2.133, -4.816, -10.295, -0.505, -0.565, -0.277, 0.713]])
"""The paper's printed fast gain k (Section 5). Its state ordering and scaling are not
stated; the report only checks what it does on our fast subsystem."""


def _sha256(path):
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


class Outputs:
    """The files `reproduce` may write, checked before any work and recorded after."""

    def __init__(self, out, markdown, force, names=None, command="tlfmctl reproduce"):
        self.out = os.path.abspath(out)
        if os.path.exists(self.out) and not os.path.isdir(self.out):
            raise NotADirectoryError(f"out={out!r} exists and is not a folder")
        os.makedirs(self.out, exist_ok=True)
        if not os.access(self.out, os.W_OK):
            raise PermissionError(f"out={out!r} is not writable")
        self.manifest_path = os.path.join(self.out, MANIFEST)
        self.written = {}
        self.known = {}
        if os.path.exists(self.manifest_path):
            try:
                with open(self.manifest_path, encoding="utf-8") as fh:
                    manifest = json.load(fh)
                ours = (isinstance(manifest, dict) and "tlfmctl_version" in manifest
                        and isinstance(manifest.get("files"), dict))
            except (OSError, ValueError):
                ours = False
            if ours:
                self.known = manifest["files"]
            elif not force:
                # a file of the user's that happens to carry the manifest's name
                raise FileExistsError(
                    f"{command.split()[-1]} would overwrite {self.manifest_path}, which is "
                    "not a manifest it wrote: choose another folder, or pass force=True "
                    f"({command} --force)")
        targets = (["metrics.json", "report.md"] + [f"{stem}.png" for stem in FIGURES]
                   + [f"{stem}.png" for stem in (TRADEOFF_FIGURE, MISMATCH_FIGURE,
                                                 SPILLOVER_FIGURE, MONTE_CARLO_FIGURE)]
                   + [f"{stem}.png" for stem in DIGITAL_FIGURES]
                   + ["fig16_sampled_poles.png"]) if names is None else list(names)
        self.targets = [os.path.join(self.out, name) for name in targets]
        if markdown is not None:
            folder = os.path.dirname(os.path.abspath(markdown))
            if not os.path.isdir(folder):
                raise FileNotFoundError(f"markdown={markdown!r}: folder {folder!r} does "
                                        "not exist")
            self.targets.append(os.path.abspath(markdown))
        if not force:
            foreign = [path for path in self.targets if os.path.exists(path)
                       and self.known.get(self._key(path)) != _sha256(path)]
            if foreign:
                raise FileExistsError(
                    f"{command.split()[-1]} would overwrite {', '.join(foreign)}, which it "
                    "did not write (or which changed since): choose another folder, or "
                    f"pass force=True ({command} --force)")

    def _key(self, path):
        return os.path.relpath(path, self.out)

    def path(self, name):
        return os.path.join(self.out, name)

    def wrote(self, path):
        self.written[self._key(os.path.abspath(path))] = _sha256(path)

    def write_text(self, name, text):
        """Write `text` to `name` in the folder (atomically) and record it; return its
        path."""
        path = write_text(self.path(name), text)
        self.wrote(path)
        return str(path)

    def write_json(self, name, data, indent=1):
        """Write `data` as JSON to `name` in the folder (numpy scalars as floats) and
        record it; return its path."""
        return self.write_text(name, json.dumps(data, indent=indent, default=float))

    def write_figure(self, stem, figure, **options):
        """Save the matplotlib `figure` as ``<stem>.png`` in the folder (`options` to
        ``savefig``), record it and close the figure; return its path."""
        import matplotlib.pyplot as plt

        path = self.path(f"{stem}.png")
        figure.savefig(path, **options)
        self.wrote(path)
        plt.close(figure)
        return path

    def write_report(self, name, render, markdown):
        """Write ``render(image_prefix)`` to `name` in the folder and, if given, to
        `markdown` with image links relative to it; return the folder's copy."""
        path = self.write_text(name, render(""))
        if markdown is not None:
            prefix = os.path.relpath(self.out, os.path.dirname(os.path.abspath(markdown)))
            write_text(markdown, render(prefix.rstrip("/") + "/"))
            self.wrote(markdown)
        return path

    def close(self):
        files = dict(self.known)
        files.update(self.written)
        write_text(self.manifest_path, json.dumps(
            {"tlfmctl_version": __version__, "files": files}, indent=1))


TRADEOFF_FIGURE = "fig9_fast_design_tradeoff"
"""Stem of the trade-off figure (`tlfmctl.studies.tradeoff_plot`)."""


MISMATCH_FIGURE = "fig10_model_mismatch"
"""Stem of the model-mismatch figure (`tlfmctl.studies.mismatch_plot`)."""


SPILLOVER_FIGURE = "fig11_spillover"
"""Stem of the spillover figure (`tlfmctl.studies.spillover_plot`)."""


FRONT_FIGURE = "fig20_tracking_front"
"""Stem of the tracking fronts' figure (`tlfmctl.rig.TrackingFront.plot`)."""


MONTE_CARLO_FIGURE = "fig12_monte_carlo"
"""Stem of the Monte-Carlo figure (`tlfmctl.studies.monte_carlo_plot`)."""


MONTE_CARLO_SEED = 0
"""Seed of the report's Monte-Carlo draws."""


DELAY_SAMPLES = 10
"""The most samples of input delay the digital section's delay margins try
(`tlfmctl.studies.digital_delay_margin`)."""


DIGITAL_SAMPLE_TIME = 0.002
"""The rig's sample time (s): 500 Hz, zero-order hold (../shared/rig-data README)."""


DIGITAL_FIGURES = {"fig13_digital_joint_tracking": FIGURES["fig2_joint_tracking"],
                   "fig14_digital_tip_deflection": FIGURES["fig4_tip_deflection"],
                   "fig15_digital_torque": FIGURES["fig8_composite_torque"]}
"""Stems of the digital section's run figures (digital composite against digital
rigid-only); ``fig16_sampled_poles`` is the pole map."""
