#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, builds UnderLoc and runs the demo on the embedded classical
# default (no model files): register, index and query on the Oxford graf images that Debian's
# opencv-doc package ships. Output: demo-out/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if ! dpkg-query -W -f='${Status}' opencv-doc 2>/dev/null | grep -q "install ok installed"; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends opencv-doc > /dev/null
fi
scripts/build.sh
U=build/src/underloc/cli/underloc
DATA=/usr/share/doc/opencv-doc/examples/data
OUT=demo-out
rm -rf "$OUT"
mkdir -p "$OUT/db" "$OUT/queries"
# Database: graf3 among unrelated images; query: graf1 (a 40-degree viewpoint change).
for f in graf3.png box.png box_in_scene.png aloeL.jpg baboon.jpg building.jpg fruits.jpg \
         lena.jpg messi5.jpg home.jpg orange.jpg apple.jpg starry_night.jpg leuvenA.jpg \
         aero1.jpg butterfly.jpg board.jpg pic1.png stuff.jpg left01.jpg; do
  if [ -f "$DATA/$f" ]; then cp "$DATA/$f" "$OUT/db/"; fi
done
cp "$DATA/graf1.png" "$OUT/queries/"
echo "== register graf1 -> graf3"
"$U" register "$DATA/graf1.png" "$DATA/graf3.png"
echo "== index $(ls "$OUT/db" | wc -l) database images"
"$U" index --images "$OUT/db" --out "$OUT/index" --vlad-clusters 32
echo "== query"
"$U" query --index "$OUT/index" --images "$OUT/queries" --out "$OUT/query"
echo "== $OUT/query/matches.csv"
cut -d, -f1-8 "$OUT/query/matches.csv" | column -s, -t
