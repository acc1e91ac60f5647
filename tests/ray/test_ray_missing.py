"""Without Ray, ``--ray`` and ``--backend rllib`` fail with the package's error naming the extra."""

from __future__ import annotations

import sys

import pytest

from rcc_gym import cli
from rcc_gym.distributed import RayUnavailableError, evaluate_on_ray, import_ray
from rcc_gym.errors import InvalidConfigError, RccGymError


@pytest.fixture
def no_ray(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [m for m in sys.modules if m == "ray" or m.startswith("ray.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError


def test_import_ray_names_the_extra(no_ray: None) -> None:
    with pytest.raises(RayUnavailableError, match=r"rcc_gym\[ray\]") as err:
        import_ray()
    assert isinstance(err.value, RccGymError)


def test_eval_ray_without_ray_is_a_usage_error(no_ray: None, tmp_path, capsys) -> None:
    argv = ["eval", "--env", "RCC-3R-Reach-v0", "--filter", "rcc", "--agent", "reckless", "--episodes", "1"]
    with pytest.raises(SystemExit) as exit_:
        cli.main([*argv, "--out", str(tmp_path / "e.json"), "--ray"])
    assert exit_.value.code == 2
    assert "rcc_gym[ray]" in capsys.readouterr().err
    assert not (tmp_path / "e.json").exists()


def test_train_rllib_without_ray_names_the_extra(no_ray: None, tmp_path, capsys) -> None:
    from rcc_gym.train.cli import main

    argv = ["--algo", "ppo", "--backend", "rllib", "--env", "RCC-3R-Reach-v0", "--out", str(tmp_path / "run")]
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert "rcc_gym[ray]" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("combo", "message"),
    [
        (("RCC-9R-v0", "rcc", "reckless"), "env"),
        (("RCC-3R-Reach-v0", "qpp", "reckless"), "filter"),
        (("RCC-3R-Reach-v0", "rcc", "careful"), "agent"),
    ],
)
def test_bad_grid_is_named_before_ray_starts(no_ray: None, combo, message) -> None:
    with pytest.raises(InvalidConfigError, match=message):
        evaluate_on_ray([combo], episodes=2)


@pytest.mark.parametrize(("kwargs", "name"), [({"episodes": 0}, "episodes"), ({"episodes": 2, "chunk": 0}, "chunk")])
def test_bad_sizes_are_named(no_ray: None, kwargs, name) -> None:
    with pytest.raises(InvalidConfigError, match=name):
        evaluate_on_ray([("RCC-3R-Reach-v0", "rcc", "reckless")], **kwargs)
