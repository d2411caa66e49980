// The encoded-frame transform of the WebRTC page, as the headset app's: the last 4 bytes of
// each received frame are its id (big-endian); they are cut before the decoder sees the frame.
onrtctransform = (event) => {
  const { eye } = event.transformer.options;
  const strip = new TransformStream({
    transform(frame, controller) {
      const n = frame.data.byteLength;
      if (n > 4) {
        const id = new DataView(frame.data).getUint32(n - 4);
        frame.data = frame.data.slice(0, n - 4);
        self.postMessage({ eye, id, bytes: n });
      }
      controller.enqueue(frame);
    },
  });
  event.transformer.readable.pipeThrough(strip).pipeTo(event.transformer.writable);
};
