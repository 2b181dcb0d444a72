#!/usr/bin/env python3
"""Writes the malformed input files of the bad-input corpus (tests/bad-input/files/).

Run from anywhere: python3 tests/bad-input/make_files.py. The base packing is the reference
code's N16~P1e-3~0001 (tests/data/reference/packings); every file below breaks one rule of
its format (jamkit `nat_*.jamkit`, reference `ref_*.txt`) or of the study file (`study_*.toml`).
cases.txt says what each must produce.
"""
import os
import re

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "files")
REF = os.path.join(HERE, "..", "data", "reference", "packings", "N16~P1e-3~0001.txt")

text = open(REF, encoding="utf-8").read()
lines = text.splitlines()
header = next(l for l in lines if l.startswith("N ="))
body = [l for l in lines if re.match(r"^\s*-?\d", l)]
nums = lambda s: [float(t) for t in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", s)]
l_, lxx, _, lyx, lyy, p, p0 = nums(header)
parts = [nums(l) for l in body]


def ref_line(x, y, r):
    return f"{x!r} ,\t{y!r} ,\t{r!r} ,\t"


def ref_text(head=header, rows=None, open_="{", close="}"):
    rows = [ref_line(*q) for q in parts] if rows is None else rows
    out = [head, open_] + rows + ([close] if close is not None else [])
    return "\n".join(out) + "\n"


def frac(x, y):
    sy = y / lyy
    return (x - lyx * sy) / lxx, sy


def nat_head(n=16, p0v="0.001", lxxv=None, lyxv=None, lyyv=None, extra=""):
    return (
        f"jamkit-packing 1\nn = {n}\np0 = {p0v}\nlxx = {lxxv or repr(lxx)}\n"
        f"lyx = {lyxv or repr(lyx)}\nlyy = {lyyv or repr(lyy)}\n{extra}"
    )


def nat_rows():
    return [f"{frac(x, y)[0]!r} {frac(x, y)[1]!r} {r!r}" for x, y, r in parts]


def nat(head=None, rows=None):
    head = nat_head() if head is None else head
    rows = nat_rows() if rows is None else rows
    return head + "\n".join(rows) + "\n"


files = {}
# --- jamkit format -------------------------------------------------------------------------
r = nat_rows()
files["nat_valid.jamkit"] = nat()
files["nat_empty.jamkit"] = ""
files["nat_magic_only.jamkit"] = "jamkit-packing 1\n"
files["nat_version2.jamkit"] = nat().replace("jamkit-packing 1", "jamkit-packing 2", 1)
files["nat_version_text.jamkit"] = nat().replace("jamkit-packing 1", "jamkit-packing one", 1)
files["nat_no_n.jamkit"] = nat().replace("n = 16\n", "", 1)
files["nat_no_lyy.jamkit"] = nat().replace(f"lyy = {lyy!r}\n", "", 1)
files["nat_n_negative.jamkit"] = nat(nat_head(n=-16))
files["nat_n_one.jamkit"] = nat(nat_head(n=1), r[:1])
files["nat_n_17.jamkit"] = nat(nat_head(n=17))
files["nat_n_15.jamkit"] = nat(nat_head(n=15))
files["nat_n_float.jamkit"] = nat(nat_head(n="1e3"))
files["nat_n_huge.jamkit"] = nat(nat_head(n="99999999999999999999"))
files["nat_n_usize_max.jamkit"] = nat(nat_head(n="18446744073709551615"))
files["nat_n_empty.jamkit"] = nat(nat_head(n=""))
files["nat_p0_negative.jamkit"] = nat(nat_head(p0v="-1e-3"))
files["nat_p0_nan.jamkit"] = nat(nat_head(p0v="nan"))
files["nat_p0_text.jamkit"] = nat(nat_head(p0v="abc"))
files["nat_lxx_zero.jamkit"] = nat(nat_head(lxxv="0"))
files["nat_lxx_negative.jamkit"] = nat(nat_head(lxxv="-9.5"))
files["nat_lyy_inf.jamkit"] = nat(nat_head(lyyv="inf"))
files["nat_lyx_1e300.jamkit"] = nat(nat_head(lyxv="1e300"))
files["nat_box_huge.jamkit"] = nat(nat_head(lxxv="1e6", lyyv="1e6"))
files["nat_box_tiny.jamkit"] = nat(nat_head(lxxv="1.0", lyyv="1.0"))
files["nat_key_twice.jamkit"] = nat(nat_head(extra="p0 = 0.002\n"))
files["nat_bad_key.jamkit"] = nat(nat_head(extra="p 0 = 1\n"))
files["nat_empty_key.jamkit"] = nat(nat_head(extra="= 5\n"))
files["nat_seed_negative.jamkit"] = nat(nat_head(extra="seed = -1\n"))
files["nat_index_float.jamkit"] = nat(nat_head(extra="index = 1.5\n"))
files["nat_two_fields.jamkit"] = nat(rows=r[:3] + ["0.5 0.5"] + r[4:])
files["nat_four_fields.jamkit"] = nat(rows=r[:3] + ["0.5 0.5 1.0 1.0"] + r[4:])
files["nat_radius_zero.jamkit"] = nat(rows=r[:3] + [" ".join(r[3].split()[:2] + ["0"])] + r[4:])
files["nat_radius_negative.jamkit"] = nat(rows=r[:3] + [" ".join(r[3].split()[:2] + ["-1.4"])] + r[4:])
files["nat_radius_nan.jamkit"] = nat(rows=r[:3] + [" ".join(r[3].split()[:2] + ["NaN"])] + r[4:])
files["nat_sx_1e300.jamkit"] = nat(rows=r[:3] + ["1e300 0.5 1.0"] + r[4:])
files["nat_sx_text.jamkit"] = nat(rows=r[:3] + ["x 0.5 1.0"] + r[4:])
files["nat_sy_inf.jamkit"] = nat(rows=r[:3] + ["0.5 -inf 1.0"] + r[4:])
files["nat_duplicate.jamkit"] = nat(rows=r[:3] + [r[2]] + r[4:])
sx, sy, rr = r[2].split()
files["nat_duplicate_image.jamkit"] = nat(rows=r[:3] + [f"{float(sx) + 1.0!r} {float(sy) - 2.0!r} {rr}"] + r[4:])
files["nat_all_same.jamkit"] = nat(rows=[f"0.5 0.5 {q.split()[2]}" for q in r])
files["nat_no_particles.jamkit"] = nat_head()
files["nat_nul.jamkit"] = nat(rows=r[:3] + ["0.5\x000.5 1.0"] + r[4:])
files["nat_long_number.jamkit"] = nat(rows=r[:3] + ["0." + "1" * 200000 + "x 0.5 1.0"] + r[4:])
files["nat_bom_bad_version.jamkit"] = "\ufeff" + nat().replace("jamkit-packing 1", "jamkit-packing 7", 1)
files["nat_bom_valid.jamkit"] = "\ufeff" + nat()
files["nat_crlf.jamkit"] = nat().replace("\n", "\r\n")
files["nat_magic_typo.jamkit"] = nat().replace("jamkit-packing 1", "jamkit-packin 1", 1)
files["nat_p0_zero.jamkit"] = nat(nat_head(p0v="0"))
files["nat_bare_cr.jamkit"] = nat().replace("\n", "\r")
# the box 3 % larger: the packing is no longer rigid (every particle a rattler)
files["nat_not_rigid.jamkit"] = nat(nat_head(lxxv=repr(lxx * 1.03), lyxv=repr(lyx * 1.03), lyyv=repr(lyy * 1.03)))
# particle 3 a hundred thousand box lengths away (the same periodic image)
sx3, sy3, r3 = r[3].split()
files["nat_far_1e5.jamkit"] = nat(rows=r[:3] + [f"{float(sx3) + 1e5!r} {float(sy3) - 1e5!r} {r3}"] + r[4:])
# not UTF-8: written as bytes below
# --- reference format ----------------------------------------------------------------------
rr_ = [ref_line(*q) for q in parts]
files["ref_valid.txt"] = ref_text()
files["ref_empty.txt"] = ""
files["ref_comments_only.txt"] = "# nothing here\n\n"
files["ref_header_only.txt"] = header + "\n"
files["ref_no_open.txt"] = ref_text(open_="(")
files["ref_no_close.txt"] = ref_text(close=None)
files["ref_n17.txt"] = ref_text(head=header.replace("N = 16", "N = 17"))
files["ref_n15.txt"] = ref_text(head=header.replace("N = 16", "N = 15"))
files["ref_n_negative.txt"] = ref_text(head=header.replace("N = 16", "N = -16"))
files["ref_n_text.txt"] = ref_text(head=header.replace("N = 16", "N = abc"))
files["ref_n_zero.txt"] = ref_text(head=header.replace("N = 16", "N = 0"), rows=[])
files["ref_l_disagrees.txt"] = ref_text(head=re.sub(r"L = [0-9.]+", "L = 5.0", header))
files["ref_lxy.txt"] = ref_text(head=re.sub(r"L1= \{ ([0-9.]+) , [0-9.]+ \}", r"L1= { \1 , 0.5 }", header))
files["ref_l1_zero.txt"] = ref_text(head=re.sub(r"L1= \{ ([0-9.]+) ,", "L1= { 0.0 ,", header))
files["ref_lyx_1e300.txt"] = ref_text(head=re.sub(r"L2= \{ ([0-9.]+) ,", "L2= { 1e300 ,", header))
files["ref_l1_unclosed.txt"] = ref_text(head=header.split("}")[0])
files["ref_p0_negative.txt"] = ref_text(head=re.sub(r"P0= [0-9.]+", "P0= -0.001", header))
files["ref_p_nan.txt"] = ref_text(head=re.sub(r"P = [0-9.]+", "P = nan", header))
files["ref_no_p0.txt"] = ref_text(head=re.sub(r",P0= [0-9.]+ ,", ",", header))
files["ref_two_fields.txt"] = ref_text(rows=rr_[:3] + ["0.5 ,\t0.5 ,\t"] + rr_[4:])
files["ref_radius_zero.txt"] = ref_text(rows=rr_[:3] + ["0.5 ,\t0.5 ,\t0.0 ,\t"] + rr_[4:])
files["ref_x_inf.txt"] = ref_text(rows=rr_[:3] + ["inf ,\t0.5 ,\t1.0 ,\t"] + rr_[4:])
files["ref_x_1e300.txt"] = ref_text(rows=rr_[:3] + ["1e300 ,\t0.5 ,\t1.0 ,\t"] + rr_[4:])
files["ref_x_text.txt"] = ref_text(rows=rr_[:3] + ["one ,\t0.5 ,\t1.0 ,\t"] + rr_[4:])
files["ref_duplicate.txt"] = ref_text(rows=rr_[:5] + [rr_[4]] + rr_[6:])
x, y, rad = parts[4]
files["ref_duplicate_image.txt"] = ref_text(rows=rr_[:5] + [ref_line(x + lxx, y, rad)] + rr_[6:])
files["ref_two_blocks.txt"] = ref_text() + ref_text()
files["ref_second_block_bad.txt"] = ref_text() + ref_text(close=None)
files["ref_garbage.txt"] = "hello world\nthis is not a packing\n"
files["ref_bom_valid.txt"] = "\ufeff" + ref_text()
files["ref_unknown_field.txt"] = ref_text(head=header + "Q = 1 ,")
files["ref_box_huge.txt"] = ref_text(head=header.replace("L1= { 9.5393607291793076335", "L1= { 9539360.7291793076335").replace("9.5693366275464142399 }", "9569336.6275464142399 }").replace("L = 9.5543369225244207275", "L = 9554336.9225244207275"))
files["ref_bare_cr.txt"] = ref_text().replace("\n", "\r")
x3, y3, rad3 = parts[3]
files["ref_far_1e5.txt"] = ref_text(rows=rr_[:3] + [ref_line(x3 + 1e5 * lxx, y3, rad3)] + rr_[4:])
f = 1.03
files["ref_not_rigid.txt"] = ref_text(
    head=f"N = 16 ,L = {(lxx * f * lyy * f) ** 0.5!r} ,L1= {{ {lxx * f!r} , 0.0 }}  ,L2= {{ {lyx * f!r} , {lyy * f!r} }}  ,P = {p!r} ,P0= {p0!r} ,",
    rows=[ref_line(x * f, y * f, q) for x, y, q in parts],
)
# --- study files ---------------------------------------------------------------------------
ok = 'name = "bad"\nseed = 1\nn = [16]\npressure = [1e-2]\ncount = 1\n'
files["study_empty.toml"] = ""
files["study_unknown_key.toml"] = ok + "foo = 1\n"
files["study_unknown_table.toml"] = ok + "[extra]\nx = 1\n"
files["study_n_string.toml"] = ok.replace("n = [16]", 'n = "16"')
files["study_n_empty.toml"] = ok.replace("n = [16]", "n = []")
files["study_pressure_empty.toml"] = ok.replace("pressure = [1e-2]", "pressure = []")
files["study_count_zero.toml"] = ok.replace("count = 1", "count = 0")
files["study_count_negative.toml"] = ok.replace("count = 1", "count = -1")
files["study_n_odd.toml"] = ok.replace("n = [16]", "n = [15]")
files["study_n_small.toml"] = ok.replace("n = [16]", "n = [4]")
files["study_n_huge.toml"] = ok.replace("n = [16]", "n = [1000000000]")
files["study_n_float.toml"] = ok.replace("n = [16]", "n = [16.5]")
files["study_n_negative.toml"] = ok.replace("n = [16]", "n = [-16]")
files["study_pressure_tiny.toml"] = ok.replace("pressure = [1e-2]", "pressure = [1e-300]")
files["study_pressure_one.toml"] = ok.replace("pressure = [1e-2]", "pressure = [1.0]")
files["study_pressure_string.toml"] = ok.replace("pressure = [1e-2]", 'pressure = ["1e-2"]')
files["study_pressure_nan.toml"] = ok.replace("pressure = [1e-2]", "pressure = [nan]")
files["study_protocol.toml"] = ok + 'protocol = "quick"\n'
files["study_search.toml"] = ok + 'search = "leap"\n'
files["study_ladder_negative.toml"] = ok + "ladder_start = -1e-4\n"
files["study_name_int.toml"] = ok.replace('name = "bad"', "name = 5")
files["study_no_name.toml"] = ok.replace('name = "bad"\n', "")
files["study_syntax.toml"] = ok.replace("n = [16]", "n = [16,")
files["study_seed_negative.toml"] = ok.replace("seed = 1", "seed = -1")
files["study_changes_negative.toml"] = ok + "changes = -1\n"
files["study_response_string.toml"] = ok + 'response = "yes"\n'
files["study_duplicate_key.toml"] = ok + "n = [32]\n"
files["study_potential.toml"] = ok + 'potential = "lennard-jones"\n'
files["study_ok.toml"] = ok
files["study_ensemble_three.toml"] = 'name = "bad"\nseed = 1\nensembles = [[16, 1e-2, 5]]\ncount = 1\n'
files["study_ensemble_one.toml"] = 'name = "bad"\nseed = 1\nensembles = [[16]]\ncount = 1\n'
files["study_boundary_int.toml"] = ok + "boundary = 5\n"
files["study_boundary_int_list.toml"] = ok + "boundary = [5]\n"
files["study_ladder_high.toml"] = ok + 'protocol = "ladder"\nladder_start = 10.0\n'
files["nat_potential_unknown.jamkit"] = nat(nat_head(extra="potential = lj\n"))

os.makedirs(OUT, exist_ok=True)
for name, content in files.items():
    with open(os.path.join(OUT, name), "w", encoding="utf-8", newline="") as f:
        f.write(content)
binary = {
    "nat_not_utf8.jamkit": nat().encode()[:40] + b"\xff\xfe\x00garbage\n",
    "nat_latin1_comment.jamkit": b"jamkit-packing 1\n# caf\xe9\n" + nat().split("\n", 1)[1].encode(),
    "ref_not_utf8.txt": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
    "study_not_utf8.toml": b'name = "\xff"\n',
}
for name, content in binary.items():
    with open(os.path.join(OUT, name), "wb") as f:
        f.write(content)
print(f"wrote {len(files) + len(binary)} files to {OUT}")
