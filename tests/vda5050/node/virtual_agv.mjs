// vda-5050-lib's virtual AGV in a process of its own (so that a test can kill it and see its
// last will): node virtual_agv.mjs BROKER_URL MANUFACTURER SERIAL MAP_ID X Y THETA [SPEED]
import { createRequire } from "node:module";
const require = createRequire(import.meta.url);
const { AgvController, VirtualAgvAdapter } = require("vda-5050-lib");

const [brokerUrl, manufacturer, serialNumber, mapId, x, y, theta, speed] = process.argv.slice(2);
const agv = new AgvController({ manufacturer, serialNumber },
  { interfaceName: "uagv", transport: { brokerUrl }, vdaVersion: "2.0.0" },
  { agvAdapterType: VirtualAgvAdapter, publishStateInterval: 30000, publishVisualizationInterval: 500 },
  { initialPosition: { mapId, x: Number(x), y: Number(y), theta: Number(theta), lastNodeId: "start" }, vehicleSpeed: Number(speed ?? 1.5), tickRate: 10 });
await agv.start();
console.log("ready");
const stop = async () => { await agv.stop(); process.exit(0); };
process.on("SIGTERM", stop);
process.on("SIGINT", stop);
