// What facemap's pages put on window: the player's namespace (facemap/web/player.js) and the
// shaders facemap/web/shaders_es.py writes into shaders.js.
interface Window {
  facemap: any;
  FACEMAP_SHADERS: Record<string, { vertex: string; fragment: string }>;
}
