// Loads extension.js against stand-ins for `vscode` and `vscode-languageclient` and checks that it
// starts `drape lsp` (from the drape.server.path setting) for drape files, and that "drape: render
// plan" runs `drape compile` then `drape render` on the current file and shows the SVG beside it.
'use strict';

const assert = require('assert');
const fs = require('fs');
const os = require('os');
const path = require('path');
const Module = require('module');

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'drape-ext-'));
// A stand-in `drape`: `compile FILE -o DIR` writes a plan, `render PLAN -o SVG` an SVG; logs its calls.
const fake = path.join(tmp, 'drape');
const log = path.join(tmp, 'calls.log');
fs.writeFileSync(
    fake,
    `#!/bin/sh\necho "$@" >> '${log}'\ncase "$1" in\n  compile) echo plan > "$4/towel-3.plan.ron" ;;\n  render) echo '<svg id="plan-drawing"></svg>' > "$4" ;;\nesac\n`,
);
fs.chmodSync(fake, 0o755);
const strategy = path.join(tmp, 'towel', '3.drape');
fs.mkdirSync(path.dirname(strategy));
fs.writeFileSync(strategy, 'strategy towel/3 {\n}\n');

const registered = {};
const clients = [];
const errors = [];
let webview;
const vscode = {
    workspace: {
        getConfiguration: (section) => ({
            get: (key) => ({ 'server.path': fake, 'server.extraArgs': ['--debounce', '500'] })[key],
        }),
        createFileSystemWatcher: (glob) => ({ glob }),
    },
    window: {
        activeTextEditor: {
            document: { languageId: 'drape', fileName: strategy, isDirty: false, save: async () => true },
        },
        showErrorMessage: (m) => errors.push(m),
        showWarningMessage: (m) => errors.push(m),
        createWebviewPanel: (id, title) => {
            webview = { title, webview: { html: '' }, onDidDispose: () => {}, reveal: () => {} };
            return webview;
        },
    },
    commands: { registerCommand: (name, fn) => ((registered[name] = fn), { dispose() {} }) },
    ViewColumn: { Beside: -2 },
};
class LanguageClient {
    constructor(id, name, server, options) {
        Object.assign(this, { id, name, server, options });
        clients.push(this);
    }
    async start() {}
    async stop() {}
}
const load = Module._load;
Module._load = function (request, ...rest) {
    if (request === 'vscode') return vscode;
    if (request === 'vscode-languageclient/node') return { LanguageClient, TransportKind: { stdio: 0 } };
    return load.call(this, request, ...rest);
};

(async () => {
    const ext = require('../extension.js');
    const context = { subscriptions: [] };
    await ext.activate(context);
    assert.deepStrictEqual(Object.keys(registered).sort(), ['drape.renderPlan', 'drape.restartServer']);
    assert.strictEqual(clients.length, 1);
    const c = clients[0];
    assert.strictEqual(c.server.run.command, fake);
    assert.deepStrictEqual(c.server.run.args, ['lsp', '--debounce', '500']);
    assert.deepStrictEqual(c.options.documentSelector, [{ scheme: 'file', language: 'drape' }]);
    assert.ok(c.options.synchronize.fileEvents.some((w) => w.glob === '**/workcell.ron'));

    await registered['drape.renderPlan']();
    assert.deepStrictEqual(errors, []);
    const calls = fs.readFileSync(log, 'utf8').trim().split('\n');
    assert.strictEqual(calls.length, 2, calls.join('\n'));
    assert.ok(calls[0].startsWith(`compile ${strategy} -o `), calls[0]);
    assert.ok(/^render \S+towel-3\.plan\.ron -o \S+towel-3\.svg$/.test(calls[1]), calls[1]);
    assert.ok(webview.webview.html.includes('<svg id="plan-drawing">'), webview.webview.html);
    assert.strictEqual(webview.title, 'plan: towel-3');

    // No plan (compile failed): an error message, no crash.
    fs.writeFileSync(fake, `#!/bin/sh\necho "error: E0401 unreachable" >&2\nexit 1\n`);
    await registered['drape.renderPlan']();
    assert.ok(errors.length === 1 && errors[0].includes('E0401'), errors.join('\n'));
    await ext.deactivate();
    console.log('ok: the extension starts `drape lsp` and renders plans beside the text');
})().catch((e) => {
    console.error(e);
    process.exit(1);
});
