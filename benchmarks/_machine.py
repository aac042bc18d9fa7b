"""What every benchmark records about the machine it ran on: now in ``_common``.

Kept for the scripts that still import it from here (``case_studies.py``);
new code imports :func:`_common.machine_info`.
"""

from _common import cpu_model, machine_info  # noqa: F401
