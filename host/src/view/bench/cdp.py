# Evaluates a JavaScript expression in the first page of a Chromium
# started with --remote-debugging-port=PORT; prints its value.
import json, os, socket, sys, base64, struct, urllib.request
# cdp.py PORT EXPR, or cdp.py PORT --shot FILE.png: the page's screenshot.
port, expr = sys.argv[1], sys.argv[2]
shot = expr == "--shot"
pages = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list"))
url = next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
path = "/" + url.split("/", 3)[3]
s = socket.create_connection(("127.0.0.1", int(port)))
key = base64.b64encode(os.urandom(16)).decode()
s.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
          f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
head = b""
while b"\r\n\r\n" not in head:
    head += s.recv(1)
call = ({"method": "Page.captureScreenshot", "params": {"format": "png"}} if shot else
        {"method": "Runtime.evaluate", "params": {"expression": expr, "returnByValue": True}})
msg = json.dumps({"id": 1, **call}).encode()
mask = os.urandom(4)
hdr = bytes([0x81]) + (bytes([0x80 | len(msg)]) if len(msg) < 126 else bytes([0x80 | 126]) + struct.pack(">H", len(msg)))
s.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(msg)))
def read(n):
    b = b""
    while len(b) < n:
        b += s.recv(n - len(b))
    return b
while True:
    b0, b1 = read(2)
    n = b1 & 0x7f
    if n == 126: n = struct.unpack(">H", read(2))[0]
    elif n == 127: n = struct.unpack(">Q", read(8))[0]
    reply = json.loads(read(n))
    if reply.get("id") == 1:
        if shot:
            open(sys.argv[3], "wb").write(base64.b64decode(reply["result"]["data"]))
        else:
            print(json.dumps(reply["result"]["result"].get("value")))
        break
