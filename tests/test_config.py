"""config: the CPU XLA flags are added only for jaxlib versions that accept them."""

from jaxenergy import config


def test_flags_gated_by_jaxlib_version(monkeypatch):
    assert config.cpu_xla_flags_supported((0, 10, 2))
    # jaxlib 0.11.2 aborts the process on the flag (measured on the device machine)
    assert not config.cpu_xla_flags_supported((0, 11, 2))
    monkeypatch.setenv("XLA_FLAGS", "--xla_foo=1")
    monkeypatch.setattr(config, "_jaxlib_version", lambda: (0, 11, 2))
    assert config.set_cpu_xla_flags() is False
    assert config.os.environ["XLA_FLAGS"] == "--xla_foo=1"
    monkeypatch.setattr(config, "_jaxlib_version", lambda: (0, 10, 2))
    assert config.set_cpu_xla_flags() is True
    assert config.os.environ["XLA_FLAGS"] == "--xla_foo=1 --xla_cpu_use_fusion_emitters=false"
    monkeypatch.setenv("JAXENERGY_NO_CPU_FLAGS", "1")
    monkeypatch.setenv("XLA_FLAGS", "")
    assert config.set_cpu_xla_flags() is False
    assert config.os.environ["XLA_FLAGS"] == ""
