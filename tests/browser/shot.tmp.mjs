// temporary: screenshots for looking (not committed)
import { chromium } from 'playwright-core';
const [BASE, OUT, hash = '', W = '1280', H = '900', name = 'shot', script = ''] = process.argv.slice(2);
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true, args: ['--no-sandbox', '--disable-gpu'] });
const mobile = Number(W) < 600;
const ctx = await browser.newContext({ viewport: { width: Number(W), height: Number(H) }, deviceScaleFactor: mobile ? 2 : 1, isMobile: mobile, hasTouch: mobile });
const page = await ctx.newPage();
const errs = [];
page.on('pageerror', (e) => errs.push(e.message));
page.on('console', (m) => { if (m.type() === 'error') errs.push('console: ' + m.text()); });
await page.goto(BASE + '/' + hash);
await page.waitForFunction(() => window.cohray && window.cohray.counters.full >= 1, null, { timeout: 60000 }).catch(() => errs.push('no frame'));
await page.waitForFunction(() => window.cohray && window.cohray.settled, null, { timeout: 60000 }).catch(() => errs.push('not settled'));
if (script) { await eval(script); await page.waitForTimeout(300); await page.waitForFunction(() => window.cohray.settled, null, { timeout: 60000 }).catch(() => errs.push('not settled after script')); }
await page.screenshot({ path: `${OUT}/${name}.png`, fullPage: !name.endsWith('-v') });
console.log(JSON.stringify(await page.evaluate(() => ({ s: window.cohray.state, c: window.cohray.counters }))).slice(0, 1500));
console.log('errors:', errs.join(' | '));
await browser.close();
