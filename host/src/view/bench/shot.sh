# shot.sh DIR OUT.png: the view of the finished run in DIR (`blaze view
# DIR`), coloured by initial layer, the particle at the middle of the
# canvas inspected, as a 900 x 560 PNG from headless Chromium.
B=${BLAZE:-blaze}; tmp=$(mktemp -d)
$B view "$1" --port 8190 > $tmp/err 2>&1 & view=$!
until grep -q "^view:" $tmp/err 2>/dev/null; do sleep 0.1; done
chromium --headless=new --no-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \
  --remote-debugging-port=9334 --user-data-dir=$tmp/profile --window-size=900,560 \
  --hide-scrollbars http://127.0.0.1:8190/ >/dev/null 2>&1 & browser=$!
sleep 5
python3 cdp.py 9334 "const c = document.getElementById('colour'); c.value = '2';
  c.dispatchEvent(new Event('change'));
  const g = document.getElementById('gl'), x = 0.55 * g.clientWidth, y = 0.65 * g.clientHeight;
  g.dispatchEvent(new MouseEvent('mousedown', { clientX: x, clientY: y }));
  g.dispatchEvent(new MouseEvent('click', { clientX: x, clientY: y })); true"
sleep 3
python3 cdp.py 9334 --shot "$2"
kill $browser $view; wait 2>/dev/null
