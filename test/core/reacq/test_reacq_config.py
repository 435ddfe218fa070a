"""Back-correction settings and inputs: the config file's values, bad inputs rejected."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from reacq_cases import T0_NS

from gnc_replay.core import reacq as rq
from gnc_replay.errors import ConfigError, InputError


def test_core_defaults_are_the_config_file_values() -> None:
    """config/reacquisition.yaml and ReacqConfig's defaults say the same thing."""
    from pathlib import Path

    import yaml

    path = Path(__file__).resolve().parents[3] / "config" / "reacquisition.yaml"
    params = yaml.safe_load(path.read_text())["reacquisition"]["ros__parameters"]
    from_file = rq.ReacqConfig.from_mapping(params)
    default = rq.ReacqConfig()
    for name in default.__dataclass_fields__:
        assert_allclose(getattr(from_file, name), getattr(default, name), rtol=1e-12, err_msg=name)


def test_bad_inputs_are_rejected() -> None:
    t = T0_NS + np.array([0, 2, 1], dtype=np.int64)
    with pytest.raises(InputError):
        rq.SuspendHistory("bad", t, np.tile([0, 0, 0, 1.0], (3, 1)))
    with pytest.raises(InputError):
        rq.SuspendHistory("short", t[:1], np.array([[0, 0, 0, 1.0]]))
    hist = rq.SuspendHistory("ok", T0_NS + np.arange(5) * 10**9, np.tile([0, 0, 0, 1.0], (5, 1)))
    far = rq.ReacqMeasurement(T0_NS + 60 * 10**9, np.zeros(3), np.eye(3) * 1e-10)
    with pytest.raises(InputError):
        rq.reconstruct(hist, far, rq.ReacqConfig())
    with pytest.raises(InputError):
        rq.ReacqMeasurement(T0_NS, np.zeros(3), -np.eye(3))


def test_out_of_range_names_the_setting() -> None:
    with pytest.raises(ConfigError, match="reacquisition: drift_sigma must be >= 0"):
        rq.ReacqConfig(drift_sigma=np.array([-1e-8, 0.0, 0.0]))
    with pytest.raises(ConfigError, match="scale_factor_mean must be finite"):
        rq.ReacqConfig(scale_factor_mean=np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ConfigError, match=r"reacquisition: reacq_window must be >= 0\.001"):
        rq.ReacqConfig(reacq_window=0.0)
    with pytest.raises(ConfigError, match="reacq_max_fixes must be an integer"):
        rq.ReacqConfig.from_mapping({"reacq_max_fixes": 2.5})
    built = rq.ReacqConfig.from_mapping({"drift_sigma": [1e-8, 2e-8, 3e-8], "source": "ekf"})
    assert isinstance(built.drift_sigma, np.ndarray)
    assert_allclose(built.drift_sigma, [1e-8, 2e-8, 3e-8])
