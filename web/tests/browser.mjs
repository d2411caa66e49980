// The headless Chromium the page tests drive: playwright-core with the system browser
// ($CHROMIUM, else /usr/bin/chromium, both installed by scripts/setup.sh).
import { chromium } from 'playwright-core';

export function launch() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
           '--disable-sync', '--no-first-run'],
  });
}
