"""The machine description every reported timing carries."""

from ellipsemap.host import cpu_flags, cpu_name, describe


def test_the_cpu_is_described_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: AMD EPYC 7B13\nflags\t\t: fpu avx2 fma\n")
    assert cpu_name(info) == "AMD EPYC 7B13" and cpu_flags(info) == {"fpu", "avx2", "fma"}
    assert describe(info).startswith("AMD EPYC 7B13, ") and describe(info).endswith(", AVX2, no native bf16")
    info.write_text("model name\t: Xeon\nflags\t\t: avx2 avx512f amx_bf16\n")
    assert describe(info).endswith(", AVX-512, native bf16 (amx_bf16)")
