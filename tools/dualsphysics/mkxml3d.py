#!/usr/bin/env python3
"""mkxml3d.py - the DualSPHysics 5.4 solver XML (CASE.xml) of the 3D Lobovsky dam break whose
particles mkcase3d wrote (CASE.bi4 and CASE_case.txt).

The solver reads <execution><parameters>, <execution><particles> and <execution><constants>
from CASE.xml, which GenCase would write next to CASE.bi4.

  * <parameters>: those of the official 3D example examples/main/01_DamBreak/CaseDambreak_Def.xml
    (Verlet with an Euler step every 40, artificial viscosity, density diffusion of Fourtakas
    with 0.1, no shifting, the simulation domain's top at the particles' + 50 %, ...), with
    two of the 2D validation example CaseDambreakVal2D_Def.xml, which the 2D peer
    (../shared/peers/dualsphysics/mkxml.py) runs: the Wendland kernel (Kernel 2, where the 3D
    example has the cubic spline) and Visco 0.02 (where it has 0.1), so that the 2D and the
    3D comparison run the same DualSPHysics physics. TimeMax and TimeOut come from the
    command line.
  * <constants> and <particles>: from CASE_case.txt, cross-checked against the template's
    <constantsdef> (gravity, rhop0, gamma, coefsound, coefh, rhopgradient = 2) and against
    GenCase's 3D rules recomputed here (h = coefh sqrt(3 dp^2), B = c0^2 rhop0 / gamma,
    mass = rhop0 dp^3); the particle counts are checked against :func:`lattice_counts`, this
    file's mirror of mkcase3d's lattice.
  * <casedef> is informational only (the solver does not read it): the GenCase definition the
    case corresponds to.

Usage:
  mkxml3d.py --case DIR/Lob3D --tmax 0.6 --tout 0.01 --template PATH/CaseDambreak_Def.xml
"""
import argparse
import math
import sys
import xml.etree.ElementTree as ET

# The official 3D example's parameters, checked so that a different template is refused.
TEMPLATE_PARAMS = {
    "StepAlgorithm": "1", "VerletSteps": "40", "Kernel": "1",
    "ViscoTreatment": "1", "Visco": "0.1", "ViscoBoundFactor": "1",
    "DensityDT": "2", "DensityDTvalue": "0.1", "Shifting": "0",
}
# Those of CaseDambreakVal2D_Def.xml (the 2D peer's) that replace the 3D example's.
FROM_2D_EXAMPLE = {"Kernel": "2", "Visco": "0.02"}
MK_FLUID_FIRST = 1    # GenCase with <mkconfig fluidcount="9">: fluid mk = mkfluid + 1
MK_BOUND_FIRST = 11   # bound mk = mkbound + 11
EPS = 1e-9            # mkcase3d's tolerance on lattice counts (0.3 / 0.01 = 29.999...)


def lattice_counts(dp, *, tank=(1.61, 0.6, 0.15), column=(0.6, 0.3), sides="column",
                   rightwall="exact"):
    """mkcase3d's particle counts for spacing ``dp`` (m), the tank (length, wall height,
    breadth) and the column (length, height; it spans the breadth), with the same rules:
    fluid x = dp..W and z = dp..H; across, round(B / dp) rows with the side walls one
    spacing beyond them (``sides="column"``) or the rows y = dp.. up to B - dp / 2 with the
    side walls at 0 and B (``"tank"``); bed nodes x = 0, dp, ... up to the downstream wall
    less dp / 2; one layer of wall nodes z = 0..Hw on the end walls; the side walls whole
    planes over the bed's and the end walls' nodes. Returns a dict of the keys of
    CASE_case.txt: nfluid_x, nfluid_y, nfluid_z, nbed_x, nwall_z, nfluid, nb, np."""
    length, hwall, breadth = tank
    width, height = column
    if sides not in ("column", "tank") or rightwall not in ("exact", "lattice"):
        raise ValueError(f"sides must be column or tank, rightwall exact or lattice: {sides!r}, {rightwall!r}")
    nxf = math.floor(width / dp + EPS)
    nzf = math.floor(height / dp + EPS)
    nzw = math.floor(hwall / dp + EPS)
    xright = length if rightwall == "exact" else math.floor(length / dp + 0.5) * dp
    nxb = math.floor((xright - 0.5 * dp) / dp + EPS) + 1
    if sides == "column":
        nyf = max(round(breadth / dp), 1)       # half to even, as mkcase3d's nearbyint
    else:
        nyf = math.floor((breadth - 0.5 * dp) / dp + EPS)
    nb = 2 * (nxb + 1) * (nzw + 1) + nyf * (nxb + 2 * nzw + 1)
    nfluid = nxf * nyf * nzf
    return {"nfluid_x": nxf, "nfluid_y": nyf, "nfluid_z": nzf, "nbed_x": nxb, "nwall_z": nzw,
            "nfluid": nfluid, "nb": nb, "np": nb + nfluid}


def read_case_txt(path):
    d = {}
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            k, v = line.split("=", 1)
            d[k.strip()] = v.strip()
    return d


def fmt(x):
    """The shortest repr that gives the double back."""
    return repr(float(x))


def close(a, b, rel=1e-12):
    return abs(float(a) - float(b)) <= rel * max(1.0, abs(float(a)), abs(float(b)))


def check_case(info, cdef_values):
    """The list of mismatches (empty when all agree) between CASE_case.txt (``info``), the
    template's constants (``cdef_values``: name -> value) and GenCase's 3D rules."""
    bad = []
    for name, key in (("gravity z", "gravity_z"), ("rhop0", "rhop0"), ("gamma", "gamma"),
                      ("coefsound", "coefsound"), ("coefh", "coefh")):
        if not close(cdef_values[name], info[key]):
            bad.append(f"{key}={info[key]} in _case.txt, the template's {name} is {cdef_values[name]}")
    dp, g = float(info["dp"]), -float(info["gravity_z"])
    rho0, gam = float(info["rhop0"]), float(info["gamma"])
    c0 = float(info["coefsound"]) * math.sqrt(g * float(info["hswl"]))
    for name, val in (("speedsound", c0), ("h", float(info["coefh"]) * math.sqrt(3 * dp * dp)),
                      ("b", c0 * c0 * rho0 / gam), ("massfluid", rho0 * dp ** 3),
                      ("massbound", rho0 * dp ** 3)):
        if not close(val, info[name], 1e-9):
            bad.append(f"{name}={info[name]} in _case.txt, expected {val!r}")
    want = lattice_counts(dp, tank=(float(info["tank_length"]), float(info["tank_height"]),
                                    float(info["tank_breadth"])),
                          column=(float(info["column_width"]), float(info["column_height"])),
                          sides=info["side_walls_mode"], rightwall=info["right_wall_mode"])
    for k, v in want.items():
        if int(info[k]) != v:
            bad.append(f"{k}={info[k]} in _case.txt, the lattice gives {v}")
    if int(info["nb"]) != int(info["nbf"]):
        bad.append("nb != nbf: the case has only fixed boundary particles")
    return bad


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", required=True, help="case path without extension, e.g. out/Lob3D (reads Lob3D_case.txt)")
    ap.add_argument("--tmax", required=True, type=float, help="TimeMax [s]")
    ap.add_argument("--tout", required=True, type=float, help="TimeOut, interval between PART outputs [s]")
    ap.add_argument("--template", required=True, help="the official CaseDambreak_Def.xml")
    args = ap.parse_args(argv)

    info = read_case_txt(args.case + "_case.txt")
    tpl = ET.parse(args.template).getroot()
    cdef = tpl.find("casedef/constantsdef")

    def cval(tag, attr="value"):
        return cdef.find(tag).get(attr)

    if cval("rhopgradient") != "2":
        sys.exit("mkxml3d: the template's rhopgradient is not 2 (mkcase3d writes the water column's)")
    if float(cval("gravity", "x")) != 0 or float(cval("gravity", "y")) != 0:
        sys.exit("mkxml3d: the template's gravity must be along z")
    bad = check_case(info, {"gravity z": cval("gravity", "z"), "rhop0": cval("rhop0"),
                            "gamma": cval("gamma"), "coefsound": cval("coefsound"), "coefh": cval("coefh")})
    if bad:
        sys.exit("mkxml3d: " + "; ".join(bad))
    cfl = cval("cflnumber")

    params_tpl = tpl.find("execution/parameters")
    got = {p.get("key"): p.get("value") for p in params_tpl.findall("parameter")}
    for k, v in TEMPLATE_PARAMS.items():
        if got.get(k) != v:
            sys.exit(f"mkxml3d: the template's parameter {k} is {got.get(k)}, expected {v} (CaseDambreak_Def.xml)")

    case = ET.Element("case", {"app": "mkxml3d.py (GenCase stand-in) for DualSPHysics 5.4",
                               "comment": "3D Lobovsky dam break; parameters of "
                                          "examples/main/01_DamBreak/CaseDambreak_Def.xml with the "
                                          "kernel and viscosity of CaseDambreakVal2D_Def.xml"})
    casedef = ET.SubElement(case, "casedef")
    casedef.append(ET.Comment(" Informational only: the GenCase definition this case corresponds to. "
                              "Particles were generated by mkcase3d, not by GenCase. "))
    cd = ET.SubElement(casedef, "constantsdef")
    for child in cdef:
        if child.tag is ET.Comment:
            continue
        e = ET.SubElement(cd, child.tag, dict(child.attrib))
        if child.tag == "hswl":
            e.set("value", fmt(info["hswl"]))
            e.set("auto", "false")
    ET.SubElement(casedef, "mkconfig", {"boundcount": "240", "fluidcount": "9"})
    y0, y1 = float(info["side_wall_y0"]), float(info["side_wall_y1"])
    geo = ET.SubElement(casedef, "geometry")
    de = ET.SubElement(geo, "definition", {"dp": fmt(info["dp"]), "units_comment": "metres (m)"})
    ET.SubElement(de, "pointref", {"x": "0", "y": fmt(y0), "z": "0"})
    ET.SubElement(de, "pointmin", {"x": "-0.05", "y": fmt(round(y0 - 0.05, 10)), "z": "-0.05"})
    ET.SubElement(de, "pointmax", {"x": fmt(round(float(info["tank_length"]) + 0.05, 10)),
                                   "y": fmt(round(y1 + 0.05, 10)),
                                   "z": fmt(round(float(info["tank_height"]) + 0.05, 10))})
    ml = ET.SubElement(ET.SubElement(geo, "commands"), "mainlist")
    ET.SubElement(ml, "setdrawmode", {"mode": "full"})
    ET.SubElement(ml, "setmkfluid", {"mk": "0"})
    db = ET.SubElement(ml, "drawbox")
    ET.SubElement(db, "boxfill").text = "solid"
    ET.SubElement(db, "point", {"x": "0", "y": fmt(y0), "z": "0"})
    ET.SubElement(db, "size", {"x": fmt(info["column_width"]), "y": fmt(y1 - y0), "z": fmt(info["column_height"])})
    ET.SubElement(ml, "setmkbound", {"mk": "0"})
    db = ET.SubElement(ml, "drawbox")
    ET.SubElement(db, "boxfill").text = "bottom | left | right | front | back"
    ET.SubElement(db, "point", {"x": "0", "y": fmt(y0), "z": "0"})
    ET.SubElement(db, "size", {"x": fmt(info["right_wall_x"]), "y": fmt(y1 - y0), "z": fmt(info["tank_height"])})

    ex = ET.SubElement(case, "execution")
    ET.SubElement(ex, "special")
    params = ET.SubElement(ex, "parameters")
    for child in params_tpl:
        if child.tag is ET.Comment:
            continue
        e = ET.fromstring(ET.tostring(child))
        e.tail = None
        key = e.get("key") if e.tag == "parameter" else None
        if key == "TimeMax":
            e.set("value", fmt(args.tmax))
        elif key == "TimeOut":
            e.set("value", fmt(args.tout))
        elif key in FROM_2D_EXAMPLE:
            e.set("value", FROM_2D_EXAMPLE[key])
        params.append(e)

    nb, nfl, np_ = int(info["nb"]), int(info["nfluid"]), int(info["np"])
    parts = ET.SubElement(ex, "particles", {"np": str(np_), "nb": str(nb), "nbf": str(nb),
                                            "mkboundfirst": str(MK_BOUND_FIRST),
                                            "mkfluidfirst": str(MK_FLUID_FIRST)})
    ET.SubElement(parts, "fixed", {"mkbound": "0", "mk": str(MK_BOUND_FIRST), "begin": "0", "count": str(nb)})
    ET.SubElement(parts, "fluid", {"mkfluid": "0", "mk": str(MK_FLUID_FIRST), "begin": str(nb), "count": str(nfl)})

    ct = ET.SubElement(ex, "constants")
    ET.SubElement(ct, "data2d", {"value": "false"})
    ET.SubElement(ct, "data2dposy", {"value": "0", "units_comment": "metres (m)"})
    ET.SubElement(ct, "gravity", {"x": "0", "y": "0", "z": fmt(info["gravity_z"]), "units_comment": "m/s^2"})
    ET.SubElement(ct, "cflnumber", {"value": cfl})
    ET.SubElement(ct, "gamma", {"value": fmt(info["gamma"])})
    ET.SubElement(ct, "rhop0", {"value": fmt(info["rhop0"]), "units_comment": "kg/m^3"})
    ET.SubElement(ct, "dp", {"value": fmt(info["dp"]), "units_comment": "metres (m)"})
    ET.SubElement(ct, "h", {"value": fmt(info["h"]), "units_comment": "metres (m)"})
    ET.SubElement(ct, "b", {"value": fmt(info["b"]), "units_comment": "Pascal (Pa)"})
    ET.SubElement(ct, "massbound", {"value": fmt(info["massbound"]), "units_comment": "kg"})
    ET.SubElement(ct, "massfluid", {"value": fmt(info["massfluid"]), "units_comment": "kg"})
    ET.SubElement(ex, "motion")

    ET.indent(case, space="    ")
    out = args.case + ".xml"
    with open(out, "wb") as f:
        f.write(b'<?xml version="1.0" encoding="UTF-8" ?>\n')
        f.write(ET.tostring(case, encoding="utf-8"))
        f.write(b"\n")
    print(f"mkxml3d: {out}  np={np_} (bound {nb}, fluid {nfl} = {info['nfluid_x']} x {info['nfluid_y']} x "
          f"{info['nfluid_z']}) dp={fmt(info['dp'])} h={float(info['h']):.6g} B={float(info['b']):.6g} "
          f"c0={float(info['speedsound']):.6g} CFL={cfl} Kernel={FROM_2D_EXAMPLE['Kernel']} "
          f"Visco={FROM_2D_EXAMPLE['Visco']} TimeMax={fmt(args.tmax)} TimeOut={fmt(args.tout)}")


if __name__ == "__main__":
    main()
