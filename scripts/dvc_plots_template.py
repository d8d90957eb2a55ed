"""Write .dvc/plots/offline.html: DVC's plots page with vega, vega-lite and vega-embed inside it.

    pip install vl-convert-python==1.9.0.post1   # only to regenerate the file; pantry does not need it
    .venv/bin/python scripts/dvc_plots_template.py [OUT]

`dvc plots show` fills an HTML template (.dvc/config's `plots.html_template`, here this
file). DVC's own template has a `{scripts}` placeholder that dvc_render fills with three
<script src="https://cdn.jsdelivr.net/..."> tags, so with no network the page is blank.
This template has no `{scripts}`: the three libraries are one inline script, bundled by
vl-convert-python's `javascript_bundle` (the Vega project's converter, which carries the
libraries and bundles them with no download), so the page needs nothing from outside.
Vega-Lite 5.21: DVC writes Vega-Lite v5 specs. The same vl-convert version writes the
same bytes.
"""

from __future__ import annotations

import sys
from pathlib import Path

VEGA_LITE = "5.21"
OUT = Path(__file__).resolve().parents[1] / ".dvc" / "plots" / "offline.html"

PAGE = """<!DOCTYPE html>
<html>
<head>
    {refresh_tag}
    <meta charset="utf-8">
    <title>DVC Plot</title>
    <!-- Written by scripts/dvc_plots_template.py: vega VEGA_VERSION, vega-lite VL_VERSION, vega-embed EMBED_VERSION
         bundled by vl-convert-python CONVERT_VERSION (javascript_bundle), inline so that the page needs
         no network.

         vega, vega-lite, vega-embed: Copyright (c) 2015-2025, University of Washington Interactive
         Data Lab. All rights reserved. BSD-3-Clause: Redistribution and use in source and binary
         forms, with or without modification, are permitted provided that the following conditions
         are met: 1. Redistributions of source code must retain the above copyright notice, this list
         of conditions and the following disclaimer. 2. Redistributions in binary form must reproduce
         the above copyright notice, this list of conditions and the following disclaimer in the
         documentation and/or other materials provided with the distribution. 3. Neither the name of
         the copyright holder nor the names of its contributors may be used to endorse or promote
         products derived from this software without specific prior written permission. THIS
         SOFTWARE IS PROVIDED BY THE COPYRIGHT HOLDERS AND CONTRIBUTORS "AS IS" AND ANY EXPRESS OR
         IMPLIED WARRANTIES, INCLUDING, BUT NOT LIMITED TO, THE IMPLIED WARRANTIES OF MERCHANTABILITY
         AND FITNESS FOR A PARTICULAR PURPOSE ARE DISCLAIMED. IN NO EVENT SHALL THE COPYRIGHT HOLDER
         OR CONTRIBUTORS BE LIABLE FOR ANY DIRECT, INDIRECT, INCIDENTAL, SPECIAL, EXEMPLARY, OR
         CONSEQUENTIAL DAMAGES (INCLUDING, BUT NOT LIMITED TO, PROCUREMENT OF SUBSTITUTE GOODS OR
         SERVICES; LOSS OF USE, DATA, OR PROFITS; OR BUSINESS INTERRUPTION) HOWEVER CAUSED AND ON ANY
         THEORY OF LIABILITY, WHETHER IN CONTRACT, STRICT LIABILITY, OR TORT (INCLUDING NEGLIGENCE OR
         OTHERWISE) ARISING IN ANY WAY OUT OF THE USE OF THIS SOFTWARE, EVEN IF ADVISED OF THE
         POSSIBILITY OF SUCH DAMAGE.

         The d3 modules inside: Copyright Mike Bostock, ISC licence (permission to use, copy, modify
         and distribute with or without fee is granted, provided that the copyright notice and this
         permission notice appear in all copies; the software is provided "as is"). The bundle's
         other dependencies come under their own permissive licences (MIT, ISC, BSD). -->
    <script type="text/javascript">
(function () {  // the bundle's own names stay inside; it sets window.vegaEmbed, which each plot calls
BUNDLE
})();
    </script>
    <style>
        table {
            border-spacing: 15px;
        }
    </style>
</head>
<body>
    {plot_divs}
</body>
</html>
"""


def page() -> str:
    from importlib.metadata import version

    import vl_convert

    bundle = vl_convert.javascript_bundle(vl_version=VEGA_LITE)
    # dvc_render replaces these placeholders anywhere in the template, and "</script" would end
    # the inline script early: the bundle must hold neither
    for text in ("{plot_divs}", "{scripts}", "{refresh_tag}", "</script"):
        if text in bundle:
            raise SystemExit(f"the bundle holds {text!r}: it cannot go inline as it is")
    filled = PAGE.replace("VEGA_VERSION", vl_convert.get_vega_version())
    filled = filled.replace("VL_VERSION", VEGA_LITE).replace(
        "EMBED_VERSION", vl_convert.get_vega_embed_version()
    )
    filled = filled.replace("CONVERT_VERSION", version("vl-convert-python"))
    return filled.replace("BUNDLE", bundle)


def main(argv: list[str]) -> None:
    out = Path(argv[0]) if argv else OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    text = page()
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out)
    print(f"wrote {out} ({len(text.encode()) / 1e6:.2f} MB)")


if __name__ == "__main__":
    main(sys.argv[1:])
