// Tokenizes every .drape file of the repository with the extension's TextMate grammar and fails
// when a non-whitespace token has no scope beyond the root (`source.drape`), or when a file
// that is UTF-8 text (other than the deliberately broken inputs of tests/bad-input/) has a token scoped
// `invalid.illegal`.
'use strict';

const fs = require('fs');
const path = require('path');
const vsctm = require('vscode-textmate');
const oniguruma = require('vscode-oniguruma');

const here = __dirname;
const repo = path.resolve(here, '../../..');
const grammarPath = path.join(here, '../syntaxes/drape.tmLanguage.json');
const skip = new Set(['node_modules', 'target', '.git']);

function drapeFiles(dir, out) {
    for (const entry of fs.readdirSync(dir, { withFileTypes: true })) {
        if (skip.has(entry.name)) continue;
        const p = path.join(dir, entry.name);
        if (entry.isDirectory()) drapeFiles(p, out);
        else if (entry.isFile() && entry.name.endsWith('.drape')) out.push(p);
    }
    return out;
}

async function main() {
    const wasm = fs.readFileSync(require.resolve('vscode-oniguruma/release/onig.wasm')).buffer;
    await oniguruma.loadWASM(wasm);
    const registry = new vsctm.Registry({
        onigLib: Promise.resolve({
            createOnigScanner: (patterns) => new oniguruma.OnigScanner(patterns),
            createOnigString: (s) => new oniguruma.OnigString(s),
        }),
        loadGrammar: async (scope) =>
            scope === 'source.drape'
                ? vsctm.parseRawGrammar(fs.readFileSync(grammarPath, 'utf8'), grammarPath)
                : null,
    });
    const grammar = await registry.loadGrammar('source.drape');
    const files = drapeFiles(repo, []).sort();
    if (files.length < 50) throw new Error(`found only ${files.length} .drape files under ${repo}`);
    const failures = [];
    const counts = {};
    let tokens = 0;
    for (const file of files) {
        const rel = path.relative(repo, file);
        const raw = fs.readFileSync(file);
        const text = raw.toString('utf8');
        const notText = !Buffer.from(text, 'utf8').equals(raw);
        const broken = notText || rel.startsWith(path.join('tests', 'bad-input') + path.sep);
        const lines = text.split(/\r?\n/);
        let state = vsctm.INITIAL;
        lines.forEach((line, i) => {
            const r = grammar.tokenizeLine(line, state);
            state = r.ruleStack;
            for (const t of r.tokens) {
                const text = line.slice(t.startIndex, t.endIndex);
                if (text.trim() === '') continue;
                tokens++;
                const scopes = t.scopes.slice(1);
                const where = `${rel}:${i + 1}:${t.startIndex + 1}`;
                if (scopes.length === 0) failures.push(`${where}: \`${text}\` has only the root scope`);
                else if (!broken && scopes.some((s) => s.startsWith('invalid.'))) {
                    failures.push(`${where}: \`${text}\` is ${scopes.join(' ')}`);
                }
                const top = scopes[scopes.length - 1] || 'source.drape';
                counts[top] = (counts[top] || 0) + 1;
            }
        });
    }
    // A few exact expectations, so that "scoped" also means "scoped right".
    const expect = [
        ['strategy towel/3 {', ['storage.type.strategy.drape', 'entity.name.type.shape.drape']],
        ['    grasp left at right + (0, 5 cm, -60 cm) pointing (0, -1, -1)', ['keyword.control.statement.drape', 'constant.language.arm.drape', 'keyword.other.unit.drape', 'keyword.other.orientation.drape']],
        ['tune bottom = pick lowest search (20 cm, 25 cm, 27 cm) max (4 cm, 4 cm, 4 cm)', ['variable.other.constant.declaration.drape', 'support.constant.feature.drape']],
        ['    stretch to 90% of span along y at 10 cm/s', ['constant.numeric.percent.drape', 'constant.language.axis.drape', 'keyword.other.unit.drape']],
        ['    do lay_down // the lay-down', ['entity.name.function.call.drape', 'comment.line.double-slash.drape']],
        ['/// Docs.', ['comment.line.documentation.drape']],
        ['    start right holds at present', ['variable.other.pose.drape']],
        ['    move left to lift + (0, 15 cm, 0) pointing down', ['variable.other.pose.drape', 'constant.language.direction.drape']],
        ['use common::{lift, reach}', ['keyword.control.import.drape', 'punctuation.separator.namespace.drape', 'variable.other.drape']],
    ];
    for (const [line, want] of expect) {
        const got = new Set(grammar.tokenizeLine(line, vsctm.INITIAL).tokens.flatMap((t) => t.scopes));
        for (const w of want) if (!got.has(w)) failures.push(`\`${line}\`: no ${w} (got ${[...got].join(', ')})`);
    }
    const unit = grammar.tokenizeLine('wait 3 s', vsctm.INITIAL).tokens.find((t) => t.startIndex === 7);
    if (!unit || !unit.scopes.includes('keyword.other.unit.drape')) failures.push('`wait 3 s`: `s` is not a unit');
    if (failures.length) {
        console.error(failures.slice(0, 50).join('\n'));
        console.error(`FAIL: ${failures.length} problem(s) in ${files.length} files`);
        process.exit(1);
    }
    const top = Object.entries(counts).sort((a, b) => b[1] - a[1]).slice(0, 6).map(([s, n]) => `${s} ${n}`);
    console.log(`ok: ${tokens} tokens of ${files.length} .drape files all scoped (${top.join(', ')}, ...)`);
}

main().catch((e) => {
    console.error(e);
    process.exit(1);
});
