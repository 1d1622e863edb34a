#!/usr/bin/env python3
"""Write the OpenDRIVE test roads of client/tests/roads/ (standard library only, deterministic).

    python3 tools/make_test_roads.py            # writes client/tests/roads/*.xodr

Each road is a chain of plan-view geometries; the start pose (x, y, hdg) and s of every geometry is the
end of the previous one, computed here (lines and arcs in closed form, spirals by Gauss-Legendre
quadrature of the heading, paramPoly3 and poly3 by evaluating their cubics; the arc length of a cubic by
the same quadrature), so the files are continuous to rounding. The roads:

- circle_r300.xodr: one full turn of a 300 m radius circle (left), one 3.5 m driving lane each side.
- curve_r100_clothoids.xodr: 100 m straight, 50 m clothoid to R = 100 m, 100 m of arc, 50 m clothoid
  back, 100 m straight (left); one 3.5 m driving lane each side.
- param_poly3.xodr: 50 m straight, a 200 m radius left arc of 0.4 rad written as a cubic Bezier
  paramPoly3 with pRange="normalized", a 150 m radius right arc of 0.4 rad written as paramPoly3 with
  pRange="arcLength", 50 m straight.
- poly3.xodr: 50 m straight, a poly3 v = d u^3 over u in [0, 100] (curvature from 0), the arc of its end
  curvature for 50 m, a 50 m clothoid back to 0, 50 m straight.
- lanes_offset.xodr: 100 m straight, 200 m of 250 m radius left arc, 100 m straight; two lanes each side
  (1: 3.5 m, 2: 3.25 m, -1: 3.5 m, -2: 3.25 m), a laneOffset that moves the lanes 0.5 m left between
  s = 100 and 150 m (a smooth cubic), and a second lane section from s = 200 m in which lane -1 widens
  from 3.5 to 3.75 m over 100 m.
"""
import math
import os

GL_X = [0.0, -0.5384693101056831, 0.5384693101056831, -0.906179845938664, 0.906179845938664]
GL_W = [0.5688888888888889, 0.47862867049936647, 0.47862867049936647, 0.23692688505618908,
        0.23692688505618908]


def quad(f, a, b, panels):
    h = (b - a) / panels
    total = 0.0
    for i in range(panels):
        m, r = a + (i + 0.5) * h, 0.5 * h
        total += r * sum(w * f(m + r * x) for x, w in zip(GL_X, GL_W))
    return total


def cubic(c, p):
    return c[0] + p * (c[1] + p * (c[2] + p * c[3]))


def dcubic(c, p):
    return c[1] + p * (2 * c[2] + p * 3 * c[3])


class Chain:
    def __init__(self):
        self.s, self.x, self.y, self.h = 0.0, 0.0, 0.0, 0.0
        self.xml = []

    def _emit(self, length, inner):
        self.xml.append(
            f'            <geometry s="{self.s!r}" x="{self.x!r}" y="{self.y!r}" hdg="{self.h!r}" '
            f'length="{length!r}">\n                {inner}\n            </geometry>')

    def _advance_heading(self, length, heading):
        """Move along a curve of local heading heading(sigma) (relative to the start)."""
        panels = max(8, int(math.ceil(length)))
        c, s = math.cos(self.h), math.sin(self.h)
        du = quad(lambda q: math.cos(heading(q)), 0.0, length, panels)
        dv = quad(lambda q: math.sin(heading(q)), 0.0, length, panels)
        self.x += du * c - dv * s
        self.y += du * s + dv * c
        self.h += heading(length)
        self.s += length

    def line(self, length):
        self._emit(length, '<line/>')
        self._advance_heading(length, lambda q: 0.0)

    def arc(self, length, k):
        self._emit(length, f'<arc curvature="{k!r}"/>')
        self._advance_heading(length, lambda q: k * q)

    def spiral(self, length, k0, k1):
        self._emit(length, f'<spiral curvStart="{k0!r}" curvEnd="{k1!r}"/>')
        self._advance_heading(length, lambda q: k0 * q + (k1 - k0) * q * q / (2 * length))

    def _place(self, u_end, v_end, th_end, length):
        c, s = math.cos(self.h), math.sin(self.h)
        self.x += u_end * c - v_end * s
        self.y += u_end * s + v_end * c
        self.h += th_end
        self.s += length

    def param_poly3(self, u, v, p_range, p_end):
        speed = lambda p: math.hypot(dcubic(u, p), dcubic(v, p))
        length = quad(speed, 0.0, p_end, 400)
        if p_range == 'arcLength':
            # Scale the parameter so that it runs over [0, length].
            f = p_end / length
            u = [u[0], u[1] * f, u[2] * f * f, u[3] * f ** 3]
            v = [v[0], v[1] * f, v[2] * f * f, v[3] * f ** 3]
            p_end = length
        names = ['aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV']
        attrs = ' '.join(f'{n}="{c!r}"' for n, c in zip(names, u + v))
        self._emit(length, f'<paramPoly3 {attrs} pRange="{p_range}"/>')
        self._place(cubic(u, p_end), cubic(v, p_end), math.atan2(dcubic(v, p_end), dcubic(u, p_end)),
                    length)

    def poly3(self, coeffs, u_end):
        length = quad(lambda q: math.hypot(1.0, dcubic(coeffs, q)), 0.0, u_end, 400)
        a, b, c, d = coeffs
        self._emit(length, f'<poly3 a="{a!r}" b="{b!r}" c="{c!r}" d="{d!r}"/>')
        self._place(u_end, cubic(coeffs, u_end), math.atan(dcubic(coeffs, u_end)), length)


def bezier_arc(r, phi):
    """A circular arc (radius r, angle phi > 0 left, < 0 right) as a cubic Bezier over p in [0, 1]."""
    side = 1.0 if phi > 0 else -1.0
    phi = abs(phi)
    k = 4.0 / 3.0 * math.tan(phi / 4.0) * r
    p0, p1 = (0.0, 0.0), (k, 0.0)
    p3 = (r * math.sin(phi), side * r * (1.0 - math.cos(phi)))
    p2 = (p3[0] - k * math.cos(phi), p3[1] - side * k * math.sin(phi))

    def coef(a, b, c, d):
        return [a, 3 * (b - a), 3 * (a - 2 * b + c), d - a + 3 * (b - c)]

    return coef(p0[0], p1[0], p2[0], p3[0]), coef(p0[1], p1[1], p2[1], p3[1])


def lane(lid, width_records, kind='driving', successor=None):
    widths = '\n'.join(
        f'                        <width sOffset="{so!r}" a="{a!r}" b="{b!r}" c="{c!r}" d="{d!r}"/>'
        for so, (a, b, c, d) in width_records)
    link = f'<successor id="{successor}"/>' if successor is not None else ''
    return (f'                    <lane id="{lid}" type="{kind}" level="false">\n'
            f'                        <link>{link}</link>\n{widths}\n'
            f'                    </lane>')


def section(s, left, right):
    centre = ('                <center>\n'
              '                    <lane id="0" type="none" level="false"/>\n'
              '                </center>')
    parts = [f'            <laneSection s="{s!r}">']
    if left:
        parts += ['                <left>', *left, '                </left>']
    parts.append(centre)
    if right:
        parts += ['                <right>', *right, '                </right>']
    parts.append('            </laneSection>')
    return '\n'.join(parts)


def simple_lanes(width=3.5):
    return [section(0.0, [lane(1, [(0.0, (width, 0.0, 0.0, 0.0))])],
                    [lane(-1, [(0.0, (width, 0.0, 0.0, 0.0))])])]


def document(name, chain, sections, offsets=()):
    offs = '\n'.join(
        f'            <laneOffset s="{s!r}" a="{a!r}" b="{b!r}" c="{c!r}" d="{d!r}"/>'
        for s, (a, b, c, d) in offsets)
    lanes = '\n'.join(x for x in [offs, *sections] if x)
    geoms = '\n'.join(chain.xml)
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<!-- Generated by tools/make_test_roads.py for the dsas client tests. -->
<OpenDRIVE>
    <header revMajor="1" revMinor="7" name="{name}" version="1.00"/>
    <road name="{name}" length="{chain.s!r}" id="1" junction="-1">
        <link/>
        <planView>
{geoms}
        </planView>
        <lanes>
{lanes}
        </lanes>
    </road>
</OpenDRIVE>
'''


def roads():
    out = {}
    c = Chain()
    c.arc(2.0 * math.pi * 300.0, 1.0 / 300.0)
    out['circle_r300.xodr'] = document('circle_r300', c, simple_lanes())

    c = Chain()
    c.line(100.0)
    c.spiral(50.0, 0.0, 0.01)
    c.arc(100.0, 0.01)
    c.spiral(50.0, 0.01, 0.0)
    c.line(100.0)
    out['curve_r100_clothoids.xodr'] = document('curve_r100_clothoids', c, simple_lanes())

    c = Chain()
    c.line(50.0)
    u, v = bezier_arc(200.0, 0.4)
    c.param_poly3(u, v, 'normalized', 1.0)
    u, v = bezier_arc(150.0, -0.4)
    c.param_poly3(u, v, 'arcLength', 1.0)
    c.line(50.0)
    out['param_poly3.xodr'] = document('param_poly3', c, simple_lanes())

    c = Chain()
    c.line(50.0)
    d = 0.005 / 600.0
    c.poly3([0.0, 0.0, 0.0, d], 100.0)
    slope = 3 * d * 100.0 ** 2
    k_end = 6 * d * 100.0 / (1 + slope * slope) ** 1.5
    c.arc(50.0, k_end)
    c.spiral(50.0, k_end, 0.0)
    c.line(50.0)
    out['poly3.xodr'] = document('poly3', c, simple_lanes())

    c = Chain()
    c.line(100.0)
    c.arc(200.0, 1.0 / 250.0)
    c.line(100.0)
    const = lambda w: (w, 0.0, 0.0, 0.0)
    first = section(0.0,
                    [lane(2, [(0.0, const(3.25))], successor=2), lane(1, [(0.0, const(3.5))], successor=1)],
                    [lane(-1, [(0.0, const(3.5))], successor=-1), lane(-2, [(0.0, const(3.25))], successor=-2)])
    second = section(200.0,
                     [lane(2, [(0.0, const(3.25))]), lane(1, [(0.0, const(3.5))])],
                     [lane(-1, [(0.0, (3.5, 0.0025, 0.0, 0.0)), (100.0, const(3.75))]),
                      lane(-2, [(0.0, const(3.25))])])
    rise, span = 0.5, 50.0
    offsets = [(0.0, const(0.0)), (100.0, (0.0, 0.0, 3 * rise / span ** 2, -2 * rise / span ** 3)),
               (150.0, const(rise))]
    out['lanes_offset.xodr'] = document('lanes_offset', c, [first, second], offsets)
    return out


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    dest = os.path.join(here, '..', 'client', 'tests', 'roads')
    os.makedirs(dest, exist_ok=True)
    for name, text in roads().items():
        with open(os.path.join(dest, name), 'w', encoding='utf-8') as f:
            f.write(text)
        print(os.path.normpath(os.path.join(dest, name)))


if __name__ == '__main__':
    main()
