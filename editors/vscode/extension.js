// The drape extension: starts `drape lsp` (the language server) for .drape files, and renders the
// current strategy's plan (`drape compile`, then `drape render`) beside the text.
'use strict';

const vscode = require('vscode');
const cp = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');
const { LanguageClient, TransportKind } = require('vscode-languageclient/node');

let client;

function serverCommand() {
    const config = vscode.workspace.getConfiguration('drape');
    return {
        command: config.get('server.path') || 'drape',
        args: ['lsp', ...(config.get('server.extraArgs') || [])],
    };
}

async function startClient(context) {
    const { command, args } = serverCommand();
    const run = { command, args, transport: TransportKind.stdio };
    client = new LanguageClient(
        'drape',
        'drape language server',
        { run, debug: run },
        {
            documentSelector: [{ scheme: 'file', language: 'drape' }],
            synchronize: {
                // Workcells, robot descriptions and modules changed outside the editor.
                fileEvents: [
                    vscode.workspace.createFileSystemWatcher('**/workcell.ron'),
                    vscode.workspace.createFileSystemWatcher('**/*.drape'),
                ],
            },
        },
    );
    try {
        await client.start();
    } catch (e) {
        vscode.window.showErrorMessage(
            `drape: cannot start \`${command} lsp\` (${e.message || e}); set drape.server.path to the drape binary`,
        );
    }
}

function execFile(command, args, cwd) {
    return new Promise((resolve) => {
        cp.execFile(command, args, { cwd, maxBuffer: 16 << 20 }, (error, stdout, stderr) => {
            resolve({ code: error ? (typeof error.code === 'number' ? error.code : -1) : 0, stdout, stderr, error });
        });
    });
}

let panel;

async function renderPlan() {
    const editor = vscode.window.activeTextEditor;
    if (!editor || editor.document.languageId !== 'drape') {
        vscode.window.showWarningMessage('drape: open a strategy (.drape) to render its plan');
        return;
    }
    const doc = editor.document;
    if (doc.isDirty && !(await doc.save())) {
        return;
    }
    const { command } = serverCommand();
    const out = fs.mkdtempSync(path.join(os.tmpdir(), 'drape-render-'));
    const cwd = path.dirname(doc.fileName);
    const compiled = await execFile(command, ['compile', doc.fileName, '-o', out], cwd);
    const plans = fs.existsSync(out) ? fs.readdirSync(out).filter((f) => f.endsWith('.plan.ron')) : [];
    if (plans.length === 0) {
        const why = (compiled.stderr || String(compiled.error || '')).trim();
        vscode.window.showErrorMessage(`drape: no plan for ${path.basename(doc.fileName)}: ${why.slice(0, 600)}`);
        return;
    }
    const svgs = [];
    for (const plan of plans) {
        const svg = path.join(out, plan.replace(/\.plan\.ron$/, '.svg'));
        const rendered = await execFile(command, ['render', path.join(out, plan), '-o', svg], cwd);
        if (!fs.existsSync(svg)) {
            vscode.window.showErrorMessage(`drape render failed: ${(rendered.stderr || '').slice(0, 600)}`);
            return;
        }
        svgs.push({ name: plan.replace(/\.plan\.ron$/, ''), svg: fs.readFileSync(svg, 'utf8') });
    }
    if (!panel) {
        panel = vscode.window.createWebviewPanel('drapePlan', 'drape plan', vscode.ViewColumn.Beside, {
            enableScripts: false,
        });
        panel.onDidDispose(() => {
            panel = undefined;
        });
    }
    panel.title = `plan: ${svgs.map((s) => s.name).join(', ')}`;
    const body = svgs.map((s) => `<h3>${s.name}</h3><div class="plan">${s.svg}</div>`).join('\n');
    panel.webview.html = `<!DOCTYPE html><html><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; style-src 'unsafe-inline'; img-src data:;">
<style>body { background: #fff; color: #000; font-family: sans-serif; } .plan svg { max-width: 100%; height: auto; }</style>
</head><body>${body}</body></html>`;
    panel.reveal(vscode.ViewColumn.Beside, true);
}

async function activate(context) {
    context.subscriptions.push(vscode.commands.registerCommand('drape.renderPlan', renderPlan));
    context.subscriptions.push(
        vscode.commands.registerCommand('drape.restartServer', async () => {
            if (client) {
                await client.stop();
            }
            await startClient(context);
        }),
    );
    await startClient(context);
}

async function deactivate() {
    if (client) {
        await client.stop();
    }
}

module.exports = { activate, deactivate };
