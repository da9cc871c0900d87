// What the page believes about the rig, in one place: the last GET /status answer, the link,
// the interlock and the catalogues. Modules read it; status.js writes it and emits 'status'.
export const state = {
  status: null,        // last GET /api/v1/status body, null while the server is unreachable
  activeRun: null,     // status.run: {id, state, phase, t, strategy, pace} or null
  link: 'connecting',  // 'up' | 'lost' | 'connecting'  (live WebSocket and REST together)
  interlock: null,     // {latched, reason, run, since} from the server (issue 7 latch)
  strategies: [],
  slipParams: [],      // GET /strategies "slip_params": the slip block's schema
  schema: null,        // GET /schema: {safety: [ParamSpec], rig: [ParamSpec]}
  sequences: [],
  runInfo: new Map(),  // id -> GET /runs/{id} body (strategy, params, sequence), for the header
  startedHere: new Set(),
};
